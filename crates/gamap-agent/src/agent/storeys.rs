//! The agent on more than one storey (`[agent] storeys = "multi"`): a map per storey, stairs as
//! places to go, STOP only on the storey where the target was seen.
//!
//! Everything comes from the agent's own sensing ([`crate::mapping::storeys`]): its storey from
//! its height, stairs from depth. Each storey keeps what a one-storey agent keeps — obstacle,
//! explored and GA maps, planner, target points, places given up — and only the current one is
//! updated; points above or below the current storey's band are left out of its maps. A stair
//! to a storey not visited yet is one more frontier, at its foot's path length plus its own,
//! with nothing scored for it (`[agent] stair_choice = "as_frontier"`; `"when_explored"` takes
//! it only once the storey is explored); a stair back to a storey visited, or any stair when
//! the current storey has no reachable frontier left, is taken then (every method alike: what
//! is left to explore decides, as the frontier rule does on one storey); the agent follows the
//! flight to its top with the ordinary actions on the current storey's map, where the flight's
//! cells are passable, and enters the other storey when its height settles there. A flight it
//! cannot follow is refused and never chosen again. On a house of one storey no stair is ever
//! found, so the agent acts exactly as the one-storey agent.

use nalgebra::{Point2, Vector2};
use serde::Serialize;

use super::{Agent, AgentError, Mode, StepTrace, confirm};
use crate::config::{Config, StairChoice};
use crate::mapping::storeys::{
    HeightMap, MIN_STOREY_GAP_M, STOREY_TOLERANCE_M, StairDirection, StoreyTracker,
    floor_height_seen,
};
use crate::mapping::{Cell, GridSpec, Maps};
use crate::planning::{Plan, PlanStatus, Planner};
use gamap_task::Observation;
use gamap_task::observation::Action;

/// A flight whose foot is not reached in this many steps is refused (across a large storey
/// and round the flight's end).
const FOOT_PATIENCE: usize = 120;
/// A flight not followed to its top in this many steps from its foot is refused (a 3 m flight
/// is about 20 forward steps; turning onto it and re-planning take the rest).
const CLIMB_PATIENCE: usize = 50;
/// Steps at the flight's top (or past the highest step the storey's map shows, see
/// [`crate::mapping::storeys::MAX_SURFACE_HEIGHT_M`]) without the height settling on a storey
/// before it is refused: the navmesh runs on past a flight's foot as a ramp for a metre or
/// more, and turning off the flight into its hall takes a few steps.
const TOP_PATIENCE: usize = 20;
/// Past a flight's exit the agent heads for the point this far ahead of it on the flight's
/// axis, metres: back onto the axis when off it, without turning into a side wall.
const STEER_LOOKAHEAD_M: f64 = 1.0;
/// Half the width of the corridor kept passable along a flight the agent came by, metres (a
/// flight is at least 0.8 m wide).
const CORRIDOR_HALF_WIDTH_M: f64 = 0.35;
/// A flight found again within this of a known one's foot is the same flight, metres.
const SAME_FLIGHT_M: f64 = 1.0;
/// Goal dilation at a flight's exit, metres.
const EXIT_DILATION_M: f64 = 0.25;
/// Goal dilation at a flight's foot, metres: its estimate is good to a cell or so.
const FOOT_DILATION_M: f64 = 0.35;

/// What a step did with stairs, for the trace, the recordings and the decisive steps.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "event")]
pub enum StairEvent {
    /// A stair was chosen.
    Taken {
        /// Up or down.
        direction: StairDirection,
        /// Why it was chosen.
        because: StairReason,
    },
    /// A stair could not be followed; it is not chosen again.
    Refused,
    /// The agent entered another storey.
    Entered {
        /// The storey entered.
        storey: usize,
        /// Whether it had not been on it before.
        is_new: bool,
    },
}

/// Why a stair was taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StairReason {
    /// Weighed as a frontier to a storey not visited yet, it won (`stair_choice =
    /// "as_frontier"`).
    AsFrontier,
    /// Nothing reachable was left to explore on this storey.
    StoreyExplored,
    /// The target was seen beyond it, up or down its well.
    TargetSeen,
}

/// A flight the agent knows, on the storey it was seen from.
#[derive(Clone, Debug)]
pub struct KnownStair {
    /// Up or down from this storey.
    pub direction: StairDirection,
    /// Where it leaves this storey's floor (world XY).
    pub foot: Point2<f64>,
    /// Where it arrives, as far as seen (world XY).
    pub exit: Point2<f64>,
    /// Its far level as far as seen, relative to this storey's floor (negative down), metres.
    pub rise_m: f64,
    /// The storey it leads to, once taken.
    pub to: Option<usize>,
    /// It could not be followed.
    pub refused: bool,
    /// The target was seen beyond it (up or down its well) since it was last taken.
    pub target_beyond: bool,
    /// Cells of this storey's fine grid kept passable while following it (its obstacle points
    /// are the steps themselves).
    passable: Vec<usize>,
}

/// A flight to a storey not visited yet, weighed beside the frontiers.
pub(super) struct StairFrontier {
    /// Its index among the current storey's known stairs.
    pub stair: usize,
    /// The cells that count as its foot.
    pub cells: Vec<Cell>,
    /// Foot to exit as seen, metres: added to the path's length to the foot.
    pub length_m: f64,
}

/// What one storey keeps while the agent is on another.
pub(super) struct FloorState {
    maps: Maps,
    planner: Planner,
    current_goal: Option<Point2<f64>>,
    blacklist: Vec<Point2<f64>>,
    target_points: Vec<Point2<f64>>,
    evidence: confirm::Evidence,
    rejected: Vec<Point2<f64>>,
    best_scores: Vec<f32>,
    inspecting: Option<Cell>,
    inspected: Vec<Point2<f64>>,
}

impl FloorState {
    /// A storey not mapped yet, its maps centred on `position`.
    fn fresh(position: Point2<f64>, config: &Config) -> Result<Self, AgentError> {
        Ok(Self {
            maps: Maps::centered(position, config.mapping.clone())?,
            planner: Planner::new(config.planner.clone()),
            current_goal: None,
            blacklist: Vec::new(),
            target_points: Vec::new(),
            evidence: confirm::Evidence::default(),
            rejected: Vec::new(),
            best_scores: Vec::new(),
            inspecting: None,
            inspected: Vec::new(),
        })
    }
}

/// A climb in progress.
#[derive(Clone, Copy, Debug)]
struct Climb {
    stair: usize,
    started: usize,
    /// At the foot: following the flight (before: walking to its foot on the floor's map).
    on_flight: bool,
    at_top: usize,
}

/// The multi-storey agent's state.
pub(super) struct Storeys {
    tracker: StoreyTracker,
    /// Per storey: its state while the agent is elsewhere (`None` for the current one).
    stashed: Vec<Option<FloorState>>,
    heights: Vec<HeightMap>,
    stairs: Vec<Vec<KnownStair>>,
    /// Per storey: it had no reachable frontier left when the agent last left it.
    exhausted: Vec<bool>,
    climb: Option<Climb>,
    look_around_until: usize,
    /// The agent's foot height at the last observation, world Z.
    foot_z: f64,
    /// The current storey's floor was seen in depth (or agrees with the feet).
    floor_seen: bool,
    /// This step's stair event (cleared each step).
    event: Option<StairEvent>,
    /// Facing the open way off a start that may be a flight, and since which step.
    walking_off: Option<WalkOff>,
    /// The start's storey started again on the floor the agent walked onto (it started on a
    /// flight).
    refloored: bool,
    /// Per heading seen while the start is unconfirmed (in 30° bins): the depth straight
    /// ahead, metres (beyond the sensor's range counts as its range).
    depth_ahead: Vec<(f64, f32)>,
}

/// Walking off a start that may be a flight: the heading chosen and when it began.
#[derive(Clone, Copy, Debug)]
struct WalkOff {
    yaw: f64,
    started: usize,
}

impl Storeys {
    /// The storey of the first observation, whose floor is at `floor_z`.
    pub(super) fn new(floor_z: f64, maps: &Maps) -> Result<Self, AgentError> {
        Ok(Self {
            tracker: StoreyTracker::new(floor_z),
            stashed: vec![None],
            heights: vec![height_map(maps, floor_z)?],
            stairs: vec![Vec::new()],
            exhausted: vec![false],
            climb: None,
            look_around_until: 0,
            foot_z: floor_z,
            floor_seen: false,
            event: None,
            walking_off: None,
            refloored: false,
            depth_ahead: Vec::new(),
        })
    }
}

fn height_map(maps: &Maps, floor_z: f64) -> Result<HeightMap, AgentError> {
    HeightMap::covering(maps.grid(), floor_z)
        .map_err(|e| AgentError::Map(crate::mapping::MapError::Grid(e)))
}

/// Steps the agent walks off a start that may be a flight before it gives up on it.
const WALK_OFF_PATIENCE: usize = 40;
/// Headings closer than this share one entry of the depth seen ahead, radians (about 15°:
/// half a 30° turn).
const SAME_HEADING_RAD: f64 = 0.26;

/// Whether headings `a` and `b` share one entry of the depth seen ahead.
fn same_heading(a: f64, b: f64) -> bool {
    gamap_task::geometry::wrap_angle(a - b).abs() < SAME_HEADING_RAD
}

/// Straight ahead is the middle fifth of the frame's columns and rows.
const AHEAD_FRACTION: usize = 5;

/// The median depth of the middle of the frame, metres; readings beyond the sensor's range (or
/// none) count as its range, so an open way reads deepest.
fn depth_ahead(observation: &Observation) -> f32 {
    let (w, h) = (
        observation.intrinsics.width as usize,
        observation.intrinsics.height as usize,
    );
    let far = observation.depth_clip.map_or(f32::INFINITY, |c| c.far);
    let (cw, ch) = (w / AHEAD_FRACTION, h / AHEAD_FRACTION);
    let mut values: Vec<f32> = Vec::with_capacity(cw * ch);
    for v in (h - ch) / 2..(h + ch) / 2 {
        for u in (w - cw) / 2..(w + cw) / 2 {
            let d = observation.depth[v * w + u];
            values.push(if d.is_finite() && d > 0.0 {
                d.min(far)
            } else {
                far
            });
        }
    }
    if values.is_empty() {
        return 0.0;
    }
    let mid = values.len() / 2;
    *values.select_nth_unstable_by(mid, f32::total_cmp).1
}

/// Feet and eyes agree on a floor within this, metres (a bin of [`floor_height_seen`]).
const FLOOR_AGREEMENT_M: f64 = 0.02;

/// Fine cells of `grid` within `half_width` of the segment `a`–`b`.
fn corridor(grid: &GridSpec, a: Point2<f64>, b: Point2<f64>, half_width: f64) -> Vec<usize> {
    let d = b - a;
    let len2 = d.norm_squared();
    let lo = Point2::new(a.x.min(b.x), a.y.min(b.y)) - Vector2::repeat(half_width);
    let hi = Point2::new(a.x.max(b.x), a.y.max(b.y)) + Vector2::repeat(half_width);
    let (r0, c0) = grid.world_to_cell_signed(lo);
    let (r1, c1) = grid.world_to_cell_signed(hi);
    let mut out = Vec::new();
    for r in r0.max(0)..=r1.min(grid.rows as i64 - 1) {
        for c in c0.max(0)..=c1.min(grid.cols as i64 - 1) {
            let p = grid.cell_center_signed(r, c);
            let t = if len2 > 0.0 {
                ((p - a).dot(&d) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            if (p - (a + d * t)).norm() <= half_width {
                out.push(grid.index(Cell::new(r as usize, c as usize)));
            }
        }
    }
    out
}

impl Agent {
    /// The storey the agent is on (0 = the start's; always 0 with `storeys = "single"`).
    pub fn storey(&self) -> usize {
        self.storeys.as_ref().map_or(0, |s| s.tracker.current())
    }

    /// Floor heights (world Z) of the storeys found so far, by number (the start's alone with
    /// `storeys = "single"`).
    pub fn storey_floors(&self) -> Vec<f64> {
        match &self.storeys {
            Some(s) => s.tracker.floors().to_vec(),
            None => self.floor_z.into_iter().collect(),
        }
    }

    /// The stairs known on the current storey (none with `storeys = "single"`).
    pub fn known_stairs(&self) -> &[KnownStair] {
        match &self.storeys {
            Some(s) => &s.stairs[s.tracker.current()],
            None => &[],
        }
    }

    /// World heights of the current storey's band (`None` with `storeys = "single"`): a target
    /// seen outside it, up or down a stairwell, is on another storey and no place to stop.
    pub(super) fn storey_band(&self) -> Option<(f64, f64)> {
        let floor = self.storeys.as_ref()?.tracker.floors()[self.storey()];
        Some((floor - STOREY_TOLERANCE_M, floor + MIN_STOREY_GAP_M))
    }

    /// The current storey's height map (`None` with `storeys = "single"`).
    pub fn height_map(&self) -> Option<&HeightMap> {
        self.storeys
            .as_ref()
            .map(|s| &s.heights[s.tracker.current()])
    }

    /// The maps of storey `storey` (the current one's are [`Agent::maps`]), `None` for a storey
    /// not found.
    pub fn storey_maps(&self, storey: usize) -> Option<&Maps> {
        match &self.storeys {
            Some(s) if storey == s.tracker.current() => Some(&self.maps),
            Some(s) => s.stashed.get(storey)?.as_ref().map(|f| &f.maps),
            None => (storey == 0).then_some(&self.maps),
        }
    }

    /// Swaps the current storey's state with `other`.
    fn swap_floor(&mut self, other: &mut FloorState) {
        std::mem::swap(&mut self.maps, &mut other.maps);
        std::mem::swap(&mut self.planner, &mut other.planner);
        std::mem::swap(&mut self.current_goal, &mut other.current_goal);
        std::mem::swap(&mut self.blacklist, &mut other.blacklist);
        std::mem::swap(&mut self.target_points, &mut other.target_points);
        std::mem::swap(&mut self.evidence, &mut other.evidence);
        std::mem::swap(&mut self.rejected, &mut other.rejected);
        std::mem::swap(&mut self.best_scores, &mut other.best_scores);
        std::mem::swap(&mut self.inspecting, &mut other.inspecting);
        std::mem::swap(&mut self.inspected, &mut other.inspected);
    }

    /// Before anything of the frame is mapped: follows the agent's height to its storey, and
    /// on a change puts the storey left aside and takes up the one entered.
    pub(super) fn follow_storey(&mut self, observation: &Observation) -> Result<(), AgentError> {
        let camera_height = self.config.sim.camera_height;
        let Some(storeys) = self.storeys.as_mut() else {
            return Ok(());
        };
        storeys.event = None;
        let foot_z = observation.world_from_camera.translation.vector.z - camera_height;
        storeys.foot_z = foot_z;
        let position = observation.pose.position();
        let change = storeys.tracker.observe(position, foot_z);
        if storeys.tracker.start_unconfirmed() {
            let yaw = observation.pose.yaw;
            let ahead = depth_ahead(observation);
            match storeys
                .depth_ahead
                .iter_mut()
                .find(|(y, _)| same_heading(*y, yaw))
            {
                Some(entry) => *entry = (yaw, ahead),
                None => storeys.depth_ahead.push((yaw, ahead)),
            }
        } else {
            storeys.walking_off = None;
            storeys.depth_ahead.clear();
        }
        let Some(change) = change else {
            return self.see_floor(observation);
        };
        if change.from == change.to {
            return self.start_again_on_the_floor(observation);
        }
        // The storey left: its state put aside, the flight taken remembered as leading here.
        let floor_z = storeys.tracker.floors()[change.to];
        let climb = storeys.climb.take();
        let came_by = climb.and_then(|c| {
            let foot = storeys.stairs[change.from].get(c.stair)?.foot;
            Some((c.stair, foot))
        });
        if let Some((stair, _)) = came_by
            && let Some(s) = storeys.stairs[change.from].get_mut(stair)
        {
            s.to = Some(change.to);
        }
        if change.is_new {
            storeys.stashed.push(None);
            storeys.stairs.push(Vec::new());
            storeys.exhausted.push(false);
        }
        let mut entered = match storeys.stashed[change.to].take() {
            Some(state) => state,
            None => FloorState::fresh(position, &self.config)?,
        };
        self.swap_floor(&mut entered);
        let storeys = self.storeys.as_mut().expect("checked above");
        storeys.stashed[change.from] = Some(entered);
        if change.is_new {
            let hm = height_map(&self.maps, floor_z)?;
            storeys.heights.push(hm);
            storeys.look_around_until = self.steps + self.config.policy.initial_turns;
        }
        // The flight back, from where the agent stands to where it started climbing.
        if let Some((_, from)) = came_by {
            let grid = *self.maps.grid();
            let rise_m = storeys.tracker.floors()[change.from] - floor_z;
            let direction = if rise_m < 0.0 {
                StairDirection::Down
            } else {
                StairDirection::Up
            };
            let back = &mut storeys.stairs[change.to];
            if !back
                .iter()
                .any(|s| (s.foot - position).norm() <= SAME_FLIGHT_M)
            {
                back.push(KnownStair {
                    direction,
                    foot: position,
                    exit: from,
                    rise_m,
                    to: Some(change.from),
                    refused: false,
                    target_beyond: false,
                    passable: corridor(&grid, position, from, CORRIDOR_HALF_WIDTH_M),
                });
            }
        }
        storeys.event = Some(StairEvent::Entered {
            storey: change.to,
            is_new: change.is_new,
        });
        self.take_up_floor(floor_z);
        if let Some(s) = self.storeys.as_mut() {
            s.floor_seen = !change.is_new;
        }
        self.see_floor(observation)
    }

    /// The agent started on a flight and now stands level on a floor, the start's storey from
    /// here on: what it mapped from the flight was measured from a floor that is not there
    /// (its band would leave out the floor's own objects), so the storey starts again, with a
    /// look around.
    fn start_again_on_the_floor(&mut self, observation: &Observation) -> Result<(), AgentError> {
        let position = observation.pose.position();
        let mut fresh = FloorState::fresh(position, &self.config)?;
        self.swap_floor(&mut fresh);
        let storeys = self.storeys.as_mut().expect("multi-storey state");
        let current = storeys.tracker.current();
        let floor_z = storeys.tracker.floors()[current];
        storeys.heights[current] = height_map(&self.maps, floor_z)?;
        storeys.stairs[current].clear();
        storeys.exhausted[current] = false;
        storeys.climb = None;
        storeys.floor_seen = false;
        storeys.walking_off = None;
        storeys.refloored = true;
        storeys.look_around_until = self.steps + self.config.policy.initial_turns;
        self.take_up_floor(floor_z);
        self.see_floor(observation)
    }

    /// On arriving on a storey's floor at `floor_z` (entered, or the start's found): the maps
    /// and the detector measure from it, the last goal and collisions belong to where the
    /// agent was, and the maps' band leaves out the other storeys known.
    fn take_up_floor(&mut self, floor_z: f64) {
        self.maps.set_floor_z(floor_z);
        self.floor_z = Some(floor_z);
        self.planner.forget_collisions();
        self.current_goal = None;
        self.spins_without_frontier = 0;
        let band = self.height_band();
        self.detector.set_height_band(band);
        self.narrow_height_band();
    }

    /// Until a storey's floor has been seen: where the agent's feet put it (from a scene
    /// file's navmesh, which lies 5–15 cm above the floor it covers) unless the floor seen in
    /// depth ([`floor_height_seen`]) is more than [`FLOOR_AGREEMENT_M`] away. Obstacles and
    /// stairs are measured from it: a floor 15 cm off hides everything lower, and every floor
    /// cell. The storey's maps were built from its first frames only, so its height map starts
    /// again; its obstacle and explored maps keep what they had.
    fn see_floor(&mut self, observation: &Observation) -> Result<(), AgentError> {
        let projection = self.config.mapping.projection;
        let Some(storeys) = self.storeys.as_mut() else {
            return Ok(());
        };
        if storeys.floor_seen {
            return Ok(());
        }
        let current = storeys.tracker.current();
        let floor = storeys.tracker.floors()[current];
        // A storey entered is looked for below the feet where they are now: it is entered
        // where the height settles, which near a flight's foot can be a riser or two above
        // the floor. (Not the start's while the agent may stand on a flight: the treads
        // beside it are level surfaces too.)
        let feet = if storeys.tracker.start_unconfirmed() && !storeys.refloored {
            floor
        } else {
            storeys.foot_z.min(floor)
        };
        let Some(seen) = floor_height_seen(observation, feet, &projection) else {
            return Ok(());
        };
        storeys.floor_seen = true;
        if (seen - floor).abs() <= FLOOR_AGREEMENT_M {
            return Ok(());
        }
        storeys.tracker.set_floor(current, seen);
        storeys.heights[current] = height_map(&self.maps, seen)?;
        self.maps.set_floor_z(seen);
        self.floor_z = Some(seen);
        let band = self.height_band();
        self.detector.set_height_band(band);
        Ok(())
    }

    /// After the maps took the frame: adds it to the storey's height map, finds its stairs,
    /// and narrows the maps' band once another storey is known above or below.
    pub(super) fn find_stairs(&mut self, observation: &Observation) -> Result<(), AgentError> {
        let projection = self.config.mapping.projection;
        let Some(storeys) = self.storeys.as_mut() else {
            return Ok(());
        };
        let current = storeys.tracker.current();
        let heights = &mut storeys.heights[current];
        heights
            .update(observation, &projection)
            .map_err(|e| AgentError::Map(e.into()))?;
        let grid = *self.maps.grid();
        let floors = storeys.tracker.floors();
        let here = floors[current];
        let known = &mut storeys.stairs[current];
        for region in heights.stairs() {
            let passable = corridor(&grid, region.foot, region.exit, CORRIDOR_HALF_WIDTH_M);
            // A flight whose far level is a known storey's floor leads there.
            let leads_to = (0..floors.len()).find(|&f| {
                f != current && (here + region.rise_m - floors[f]).abs() <= STOREY_TOLERANCE_M
            });
            let same = |s: &KnownStair| {
                s.direction == region.direction
                    && ((s.foot - region.foot).norm() <= SAME_FLIGHT_M
                        || (s.to.is_some() && s.to == leads_to))
            };
            match known.iter_mut().find(|s| same(s)) {
                // A flight that was taken keeps the exit where it arrived.
                Some(s) if s.to.is_some() => {}
                Some(s) => {
                    s.foot = region.foot;
                    s.exit = region.exit;
                    s.rise_m = region.rise_m;
                    s.to = leads_to;
                    s.passable = passable;
                }
                None => known.push(KnownStair {
                    direction: region.direction,
                    foot: region.foot,
                    exit: region.exit,
                    rise_m: region.rise_m,
                    to: leads_to,
                    refused: false,
                    target_beyond: false,
                    passable,
                }),
            }
        }
        self.narrow_height_band();
        Ok(())
    }

    /// Leaves out of the current maps the points at another storey's height: above, from the
    /// storey known there (or from a flight up that rises a storey's worth) less the
    /// tolerance; below, once a storey or a flight down is known, from the tolerance down.
    fn narrow_height_band(&mut self) {
        let Some(storeys) = self.storeys.as_ref() else {
            return;
        };
        let current = storeys.tracker.current();
        let here = storeys.tracker.floors()[current];
        let others = storeys.tracker.floors().iter().map(|f| f - here);
        let stairs = storeys.stairs[current].iter();
        let above = others
            .clone()
            .filter(|&d| d > 0.0)
            .chain(
                stairs
                    .clone()
                    .map(|s| s.rise_m)
                    .filter(|&r| r >= MIN_STOREY_GAP_M),
            )
            .fold(f64::INFINITY, f64::min);
        let below = others.clone().any(|d| d < 0.0)
            || stairs.clone().any(|s| s.direction == StairDirection::Down);
        let high = if above.is_finite() {
            above - STOREY_TOLERANCE_M
        } else {
            f64::INFINITY
        };
        let low = if below {
            -STOREY_TOLERANCE_M
        } else {
            f64::NEG_INFINITY
        };
        self.maps.set_height_band(low, high);
    }

    /// The storey's own look around on arrival (the start's is `[policy] initial_turns`).
    pub(super) fn looking_around_on_arrival(&self) -> bool {
        self.storeys
            .as_ref()
            .is_some_and(|s| self.steps < s.look_around_until)
    }

    /// This step's stair event, if any.
    pub(super) fn stair_event(&self) -> Option<StairEvent> {
        self.storeys.as_ref().and_then(|s| s.event)
    }

    /// Whether a climb is under way.
    pub(super) fn climbing(&self) -> bool {
        self.storeys.as_ref().is_some_and(|s| s.climb.is_some())
    }

    /// On in the flight's direction, past its exit as seen: toward the point
    /// [`STEER_LOOKAHEAD_M`] ahead on its axis (aiming at the exit itself would walk into a
    /// side wall from off the axis; heading parallel to the axis, in 30° turns, can run along
    /// one), turning toward that point when something blocks the way.
    fn steer_past(&self, trace: &StepTrace, stair: &KnownStair) -> Action {
        let pose = trace.pose;
        let Some(axis) = (stair.exit - stair.foot).try_normalize(1e-9) else {
            return if trace.collided {
                Action::TurnLeft
            } else {
                Action::MoveForward
            };
        };
        let along = (pose.position() - stair.foot).dot(&axis);
        let aim = stair.foot + axis * (along + STEER_LOOKAHEAD_M) - pose.position();
        let bearing = gamap_task::geometry::wrap_angle(aim.y.atan2(aim.x) - pose.yaw);
        let turn = self.config.planner.turn_threshold_deg.to_radians();
        if trace.collided {
            if bearing < 0.0 {
                Action::TurnRight
            } else {
                Action::TurnLeft
            }
        } else if bearing > turn {
            Action::TurnLeft
        } else if bearing < -turn {
            Action::TurnRight
        } else {
            Action::MoveForward
        }
    }

    /// With nothing reachable to explore from a start that may lie on a flight — its height
    /// not yet walked level, no floor seen at it (from a flight neither its treads nor a floor
    /// are in view: the treads fall away more steeply than the camera looks down, and the
    /// floor it maps is the one under its feet) — walks the most open way seen while looking
    /// around, turning to the next most open one when blocked, until its height settles on a
    /// floor (the storey then starts again, see [`StoreyChange`]). Returns false (leaving
    /// `trace` alone) when this does not apply or the walk ran out of patience.
    ///
    /// [`StoreyChange`]: crate::mapping::storeys::StoreyChange
    pub(super) fn walk_off_start(&mut self, trace: &mut StepTrace) -> bool {
        let steps = self.steps;
        let turn = self.config.planner.turn_threshold_deg.to_radians();
        let Some(storeys) = self.storeys.as_mut() else {
            return false;
        };
        // Begun only where no floor was seen; once begun, on until the height settles (the
        // treads beside a flight can pass for a floor in depth).
        if !storeys.tracker.start_unconfirmed()
            || storeys.refloored
            || (storeys.walking_off.is_none() && storeys.floor_seen)
        {
            storeys.walking_off = None;
            return false;
        }
        let pose = trace.pose;
        if trace.collided {
            // This way is blocked: forget it, and take the next most open one.
            if let Some(w) = storeys.walking_off.take() {
                storeys
                    .depth_ahead
                    .retain(|(y, _)| !same_heading(*y, w.yaw));
                storeys.walking_off = Some(WalkOff { yaw: f64::NAN, ..w });
            }
        }
        let started = storeys.walking_off.map_or(steps, |w| w.started);
        if steps.saturating_sub(started) > WALK_OFF_PATIENCE {
            return false;
        }
        let yaw = match storeys.walking_off {
            Some(w) if w.yaw.is_finite() => w.yaw,
            _ => {
                let Some(&(yaw, _)) = storeys
                    .depth_ahead
                    .iter()
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                else {
                    return false;
                };
                yaw
            }
        };
        storeys.walking_off = Some(WalkOff { yaw, started });
        let bearing = gamap_task::geometry::wrap_angle(yaw - pose.yaw);
        trace.mode = Mode::Explore;
        trace.action = if bearing > turn {
            Action::TurnLeft
        } else if bearing < -turn {
            Action::TurnRight
        } else {
            Action::MoveForward
        };
        true
    }

    /// Gives up the climb under way without refusing its flight (the target was seen here).
    pub(super) fn end_climb(&mut self) {
        if let Some(s) = self.storeys.as_mut() {
            s.climb = None;
        }
    }

    /// The current obstacles with `passable` cells cleared.
    fn obstacles_without(&self, passable: &[usize]) -> Vec<bool> {
        let mut obstacles = self.maps.obstacles().to_vec();
        for &i in passable {
            if let Some(o) = obstacles.get_mut(i) {
                *o = false;
            }
        }
        obstacles
    }

    /// To the flight's foot on the storey's own map, or (on the flight) along it to its exit
    /// with its corridor passable: entering from the foot keeps the agent off the flight's
    /// open side, which the corridor's cells also touch.
    fn plan_along(
        &mut self,
        trace: &StepTrace,
        stair: &KnownStair,
        on_flight: bool,
    ) -> Result<Plan, AgentError> {
        let (target, dilation) = if on_flight {
            (stair.exit, EXIT_DILATION_M)
        } else {
            (stair.foot, FOOT_DILATION_M)
        };
        let obstacles = if on_flight {
            self.obstacles_without(&stair.passable)
        } else {
            self.maps.obstacles().to_vec()
        };
        let grid = *self.maps.grid();
        let goals: Vec<(usize, usize)> = grid
            .world_to_cell(target)
            .map(|c| vec![(c.row, c.col)])
            .unwrap_or_default();
        Ok(self.planner.plan_with_dilation(
            &obstacles,
            Some(self.maps.explored()),
            &grid,
            trace.pose,
            &goals,
            dilation,
        )?)
    }

    /// With nothing reachable left to explore here: the nearest flight to a storey not yet
    /// seen, else to one left with frontiers, becomes the goal. Returns false (leaving `trace`
    /// alone) when there is none.
    pub(super) fn take_stair(&mut self, trace: &mut StepTrace) -> Result<bool, AgentError> {
        let Some(storeys) = self.storeys.as_mut() else {
            return Ok(false);
        };
        let current = storeys.tracker.current();
        storeys.exhausted[current] = true;
        let candidates: Vec<usize> = storeys.stairs[current]
            .iter()
            .enumerate()
            .filter(|(_, s)| !s.refused && s.to.is_none_or(|to| !storeys.exhausted[to]))
            .map(|(i, _)| i)
            .collect();
        // Unvisited storeys first, then the nearest.
        let position = trace.pose.position();
        let stairs = &storeys.stairs[current];
        let Some(&chosen) = candidates.iter().min_by(|&&a, &&b| {
            let key = |i: usize| (stairs[i].to.is_some(), (stairs[i].foot - position).norm());
            let (ka, kb) = (key(a), key(b));
            ka.0.cmp(&kb.0).then(ka.1.total_cmp(&kb.1))
        }) else {
            return Ok(false);
        };
        self.begin_climb(chosen, StairReason::StoreyExplored, trace)
    }

    /// With `[agent] stair_choice = "as_frontier"`: the flights from this storey to one not
    /// visited yet, to be weighed beside its frontiers (none while climbing, or otherwise).
    pub(super) fn stair_frontiers(&self) -> Vec<StairFrontier> {
        let Some(storeys) = self.storeys.as_ref() else {
            return Vec::new();
        };
        if self.config.agent.stair_choice != StairChoice::AsFrontier || storeys.climb.is_some() {
            return Vec::new();
        }
        let grid = self.maps.grid();
        let reach = (FOOT_DILATION_M / grid.resolution).round() as i64;
        storeys.stairs[storeys.tracker.current()]
            .iter()
            .enumerate()
            .filter(|(_, s)| !s.refused && s.to.is_none())
            .filter_map(|(stair, s)| {
                let foot = grid.world_to_cell(s.foot)?;
                // The cells the climb's first leg accepts as the foot (its goal dilation).
                let cells = grid.disc(foot, reach).collect();
                Some(StairFrontier {
                    stair,
                    cells,
                    length_m: (s.exit - s.foot).norm(),
                })
            })
            .collect()
    }

    /// A detection whose points lie mostly above (below) the current storey's band marks the
    /// known flight up (down) whose foot is nearest to them: the target is on the storey that
    /// flight leads to, where it may be stopped at, so the flight is taken next
    /// ([`Agent::take_stair_to_target`]). Nothing is noted while climbing (the band is still
    /// the storey left's).
    pub(super) fn note_target_beyond(&mut self, obs: &Observation, pixels: &[u32]) {
        let Some((low, high)) = self.storey_band() else {
            return;
        };
        let Some(storeys) = self.storeys.as_mut() else {
            return;
        };
        if storeys.climb.is_some() || pixels.is_empty() {
            return;
        }
        let stride = (pixels.len() / super::TARGET_POINTS_PER_FRAME).max(1);
        let (mut above, mut below, mut sampled) = (Vec::new(), Vec::new(), 0usize);
        for p in pixels
            .iter()
            .step_by(stride)
            .filter_map(|&i| obs.world_point(i as usize))
        {
            sampled += 1;
            if p.z > high {
                above.push(p.xy());
            } else if p.z < low {
                below.push(p.xy());
            }
        }
        let current = storeys.tracker.current();
        for (points, direction) in [(above, StairDirection::Up), (below, StairDirection::Down)] {
            if 2 * points.len() <= sampled {
                continue;
            }
            let centre =
                points.iter().fold(Vector2::zeros(), |a, p| a + p.coords) / points.len() as f64;
            let nearest = storeys.stairs[current]
                .iter_mut()
                .filter(|s| s.direction == direction && !s.refused)
                .min_by(|a, b| {
                    (a.foot.coords - centre)
                        .norm()
                        .total_cmp(&(b.foot.coords - centre).norm())
                });
            if let Some(stair) = nearest {
                stair.target_beyond = true;
            }
        }
    }

    /// Takes the flight the target was seen beyond, if any (to a storey visited or not).
    /// Returns false (leaving `trace` alone) when there is none.
    pub(super) fn take_stair_to_target(
        &mut self,
        trace: &mut StepTrace,
    ) -> Result<bool, AgentError> {
        let Some(storeys) = self.storeys.as_ref() else {
            return Ok(false);
        };
        let current = storeys.tracker.current();
        let Some(stair) = storeys.stairs[current]
            .iter()
            .position(|s| s.target_beyond && !s.refused)
        else {
            return Ok(false);
        };
        self.begin_climb(stair, StairReason::TargetSeen, trace)
    }

    /// Starts the climb of the current storey's flight `stair` and takes its first step.
    /// Returns false, refusing the flight, when it cannot be followed.
    pub(super) fn begin_climb(
        &mut self,
        stair: usize,
        because: StairReason,
        trace: &mut StepTrace,
    ) -> Result<bool, AgentError> {
        let Some(storeys) = self.storeys.as_mut() else {
            return Ok(false);
        };
        let current = storeys.tracker.current();
        let Some(direction) = storeys.stairs[current].get(stair).map(|s| s.direction) else {
            return Ok(false);
        };
        storeys.climb = Some(Climb {
            stair,
            started: self.steps,
            on_flight: false,
            at_top: 0,
        });
        // Whatever was seen beyond this storey's flights is looked for on the other side now
        // (kept, it would bring the agent back up the flight it came down by).
        for s in &mut storeys.stairs[current] {
            s.target_beyond = false;
        }
        storeys.event = Some(StairEvent::Taken { direction, because });
        self.climb_step(trace)
    }

    /// One step of a climb: along the flight to its exit; at the top, on until the height
    /// settles on a storey. Returns false, refusing the flight, when it cannot be followed.
    pub(super) fn climb_step(&mut self, trace: &mut StepTrace) -> Result<bool, AgentError> {
        let Some(storeys) = self.storeys.as_ref() else {
            return Ok(false);
        };
        let Some(climb) = storeys.climb else {
            return Ok(false);
        };
        let current = storeys.tracker.current();
        let stair = storeys.stairs[current][climb.stair].clone();
        trace.mode = Mode::Stair;
        trace.goal = Some(stair.exit);
        let patience = if climb.on_flight {
            CLIMB_PATIENCE
        } else {
            FOOT_PATIENCE
        };
        let overdue =
            self.steps.saturating_sub(climb.started) > patience || climb.at_top > TOP_PATIENCE;
        let mut on_flight = climb.on_flight;
        let mut plan = if overdue {
            None
        } else {
            Some(self.plan_along(trace, &stair, on_flight)?)
        };
        if !on_flight
            && plan
                .as_ref()
                .is_some_and(|p| p.status == PlanStatus::Reached)
        {
            // At the foot: on up (or down) the flight.
            on_flight = true;
            plan = Some(self.plan_along(trace, &stair, true)?);
        }
        // Up (or down) a storey's worth on the flight: at its top, whatever the map says (the
        // exit as seen may lie short of the landing, or behind the agent).
        let storeys = self.storeys.as_mut().expect("checked above");
        let here = storeys.tracker.floors()[current];
        let risen = (storeys.foot_z - here).abs() >= MIN_STOREY_GAP_M;
        let near_exit = (trace.pose.position() - stair.exit).norm() <= 2.0 * EXIT_DILATION_M;
        if on_flight && (risen || near_exit) && !overdue {
            let climb = storeys.climb.as_mut().expect("checked above");
            climb.on_flight = true;
            climb.at_top += 1;
            trace.action = self.steer_past(trace, &stair);
            return Ok(true);
        }
        match plan {
            Some(plan) if plan.status != PlanStatus::NoPath => {
                let climb = storeys.climb.as_mut().expect("checked above");
                if on_flight && !climb.on_flight {
                    climb.started = self.steps;
                }
                climb.on_flight = on_flight;
                if plan.status == PlanStatus::Reached {
                    // On the exit as seen: walk on until the height settles on a storey
                    // (turning away from a wall when the way ahead is blocked).
                    climb.at_top += 1;
                    trace.action = if trace.collided {
                        Action::TurnLeft
                    } else {
                        Action::MoveForward
                    };
                } else {
                    trace.action = plan.action;
                }
                trace.plan = Some(plan);
                Ok(true)
            }
            _ => {
                storeys.stairs[current][climb.stair].refused = true;
                storeys.climb = None;
                storeys.event = Some(StairEvent::Refused);
                Ok(false)
            }
        }
    }
}
