//! The robot's body, sensor, actions and episode budget: the `[sim]` section of a run's config.
//! The simulator renders and moves by these settings and the agent plans with the same body and
//! budget (camera height, forward step, turn angle, radius, step limit), so they live here, with
//! the task's vocabulary, rather than in the simulator the agent may not see. Defaults are
//! Habitat ObjectNav's.

use serde::{Deserialize, Serialize};

use crate::geometry::Intrinsics;
use crate::task::metrics::SUCCESS_DISTANCE;
use crate::task::named_enum;

named_enum! {
    /// How MOVE_FORWARD ends against a scene file's navmesh boundary: which habitat-sim's
    /// no-sliding step (built-in houses step on their grid, where both are the same: a blocked
    /// move does not happen). Each is replayed step for step against a reference built from that
    /// habitat-sim's own Detour (`tests/it/habitat_step.rs`, `scripts/habitat-step/`).
    #[derive(Default)]
    ForwardStepRule("forward step rule") {
        /// habitat-sim from 2021 to February 2026, on erikwijmans/recastnavigation 8eef00b
        /// (`moveAlongSurface` with `allowSliding = false`): the move crosses portals it cuts and
        /// stops at the wall crossing nearest its end; a move that crosses no wall and does not
        /// end on the navmesh does not happen. The era of GAMap's results and of HM3D's ObjectNav
        /// episodes; the default.
        #[default]
        Fork2021 => "fork-2021",
        /// habitat-sim since February 2026, on upstream Recast 1.6.0: Detour's sliding
        /// `moveAlongSurface`, then cut back to the wall crossing nearest the requested end among
        /// the polygons it visited.
        Habitat2026 => "habitat-2026",
    }
}

impl ForwardStepRule {
    fn is_default(&self) -> bool {
        *self == ForwardStepRule::default()
    }
}

named_enum! {
    /// What the depth sensor reads where no surface lies inside its `[depth_min, depth_max]`
    /// range.
    #[derive(Default)]
    DepthConvention("depth convention") {
        /// 0 for every pixel outside the range and for no return: "no measurement". gamap's
        /// own; the default, and the convention of every committed result.
        #[default]
        ZeroOutside => "zero-outside",
        /// habitat-lab's `DepthSensor` (`habitat_simulator.py`): clip to the range, so a
        /// surface beyond it reads `depth_max` ("at least that far") and one nearer, or no
        /// return at all, reads `depth_min`. habitat-lab then normalises to
        /// `(d − depth_min) / (depth_max − depth_min)`; gamap keeps metres.
        Habitat => "habitat",
    }
}

impl DepthConvention {
    fn is_default(&self) -> bool {
        *self == DepthConvention::default()
    }
}

/// Simulator settings; defaults are Habitat ObjectNav's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimConfig {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
    /// Camera height above the floor, metres.
    pub camera_height: f64,
    /// Valid depth range, metres (outside reads what `depth_convention` says).
    pub depth_min: f32,
    /// Valid depth range, metres (outside reads what `depth_convention` says).
    pub depth_max: f32,
    /// What depth outside the range reads (written only when not the default, so configs from
    /// before it hash as they did).
    #[serde(default, skip_serializing_if = "DepthConvention::is_default")]
    pub depth_convention: DepthConvention,
    /// MOVE_FORWARD distance, metres.
    pub forward_step: f64,
    /// TURN_LEFT / TURN_RIGHT angle, degrees.
    pub turn_angle_deg: f64,
    /// Episode step limit.
    pub max_steps: usize,
    /// Success radius around the view points, metres.
    pub success_distance: f64,
    /// Agent body and navigability grid.
    pub nav: NavParams,
    /// Agent radius a scene file's navmesh is built with, metres; unset, the agent's
    /// (`nav.agent_radius`, habitat's 0.18). Recast's conservative voxelisation keeps about
    /// 0.04 m more clearance than the radius, so gamap's exported houses, whose episodes were
    /// sampled for the built-in agent's 0.18 m clearance, match the built-in houses with 0.15.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub navmesh_radius: Option<f64>,
    /// Which habitat-sim's MOVE_FORWARD a scene file's navmesh follows (written only when not
    /// the default, so configs from before it hash as they did).
    #[serde(default, skip_serializing_if = "ForwardStepRule::is_default")]
    pub forward_step_rule: ForwardStepRule,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            hfov_deg: 79.0,
            camera_height: 0.88,
            depth_min: 0.5,
            depth_max: 5.0,
            depth_convention: DepthConvention::ZeroOutside,
            forward_step: 0.25,
            turn_angle_deg: 30.0,
            max_steps: 500,
            success_distance: SUCCESS_DISTANCE,
            nav: NavParams::default(),
            navmesh_radius: None,
            forward_step_rule: ForwardStepRule::Fork2021,
        }
    }
}

impl SimConfig {
    /// The camera intrinsics these settings describe.
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::from_hfov(self.width, self.height, self.hfov_deg.to_radians())
    }

    /// The depth sensor's valid range.
    pub fn depth_range(&self) -> DepthRange {
        DepthRange {
            min: self.depth_min,
            max: self.depth_max,
            convention: self.depth_convention,
        }
    }
}

/// Agent and grid parameters of the navigability ground truth.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct NavParams {
    /// Grid cell side in metres.
    pub cell_size: f64,
    /// Agent cylinder radius in metres (Habitat: 0.18).
    pub agent_radius: f64,
    /// Agent height in metres (Habitat: 0.88); geometry above it does not block.
    pub agent_height: f64,
    /// Geometry entirely below this height (floors, rugs, thresholds) does not block.
    pub floor_clearance: f64,
}

impl Default for NavParams {
    fn default() -> Self {
        Self {
            cell_size: 0.05,
            agent_radius: 0.18,
            agent_height: 0.88,
            floor_clearance: 0.1,
        }
    }
}

/// Valid z-depth interval of the depth sensor, and what surfaces outside it read.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthRange {
    /// Nearest valid depth, metres.
    pub min: f32,
    /// Farthest valid depth, metres.
    pub max: f32,
    /// What a pixel outside `[min, max]`, or with no return, reads.
    pub convention: DepthConvention,
}

impl Default for DepthRange {
    /// Habitat's ObjectNav depth sensor range, 0.5–5.0 m, reading 0 outside.
    fn default() -> Self {
        Self {
            min: 0.5,
            max: 5.0,
            convention: DepthConvention::ZeroOutside,
        }
    }
}

impl DepthRange {
    /// What the sensor reads for a surface at z-depth `z` (`+∞` = no return).
    #[inline(always)]
    pub fn read(&self, z: f32) -> f32 {
        match self.convention {
            DepthConvention::ZeroOutside => {
                if z >= self.min && z <= self.max {
                    z
                } else {
                    0.0
                }
            }
            DepthConvention::Habitat => {
                if z.is_finite() {
                    z.clamp(self.min, self.max)
                } else {
                    self.min
                }
            }
        }
    }

    /// What the observation says of its clipped values: `Some` when readings of exactly `min`
    /// or `max` are the sensor's bounds rather than surfaces (habitat's convention).
    pub fn clip(&self) -> Option<DepthClip> {
        match self.convention {
            DepthConvention::ZeroOutside => None,
            DepthConvention::Habitat => Some(DepthClip {
                near: self.min,
                far: self.max,
            }),
        }
    }
}

/// The bounds a clipping depth sensor writes in place of surfaces outside its range: a reading
/// `≤ near` means "nearer, or no return" (no measurement); `≥ far` means "at least `far` away"
/// (nothing in the way up to `far`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthClip {
    /// The range's near bound, metres.
    pub near: f32,
    /// The range's far bound, metres.
    pub far: f32,
}
