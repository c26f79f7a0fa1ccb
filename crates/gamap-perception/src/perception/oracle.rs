//! The *privileged* oracle scorer: perfect perception from the simulator's part and instance
//! labels, matched to the attribute words. It stands in for CLIP until the perception backend
//! exists and stays as the perfect-perception ablation.

use crate::attributes::AttributeSet;
use crate::perception::LevelAggregation;
use crate::perception::pyramid::Pyramid;
use crate::perception::scorer::{PerceptionError, PrivilegedScorer, ScoreOutput};
use gamap_task::Observation;
use gamap_task::geometry::patch_bounds;
use gamap_task::task::Category;
use gamap_task::task::truth::FrameTruth;
use gamap_task::task::truth::PartKind;

/// Which labelled surfaces an attribute phrase denotes.
#[derive(Clone, Debug, PartialEq)]
pub struct AttributeMatcher {
    /// Categories the phrase is restricted to (empty = any).
    categories: Vec<Category>,
    /// Parts the phrase names (empty = the whole object).
    parts: Vec<PartKind>,
}

/// Categories an affordance verb applies to (hand-written common sense).
fn affordance_categories(word: &str) -> &'static [Category] {
    use Category::*;
    match word {
        "sitting" | "sit" | "seating" => &[Chair, Sofa],
        "resting" | "relaxing" => &[Chair, Sofa, Bed],
        "lounging" => &[Sofa],
        "lying" | "sleeping" | "napping" => &[Bed, Sofa],
        "working" | "desk" => &[Chair, Desk],
        "defecating" | "urinating" | "flushing" | "flush" => &[Toilet],
        "watching" | "displaying" | "entertainment" | "viewing" => &[TvMonitor],
        "decorating" | "watering" | "growing" => &[Plant],
        _ => &[],
    }
}

/// Categories a noun in a phrase names.
fn category_word(word: &str) -> &'static [Category] {
    use Category::*;
    match word {
        "chair" | "chairs" => &[Chair],
        "sofa" | "couch" => &[Sofa],
        "bed" => &[Bed],
        "toilet" => &[Toilet],
        "tv" | "television" | "monitor" => &[TvMonitor],
        "plant" | "plants" => &[Plant],
        "table" => &[Table],
        _ => &[],
    }
}

/// Parts a noun in a phrase names.
fn part_word(word: &str) -> &'static [PartKind] {
    use PartKind::*;
    match word {
        "backrest" | "back" => &[Backrest, BackCushion],
        "seat" => &[Seat, SeatCushion, ToiletSeat],
        "cushion" | "cushions" => &[SeatCushion, BackCushion],
        "upholstery" => &[SeatCushion, BackCushion, SofaBase, Armrest],
        "leg" | "legs" => &[Leg],
        "armrest" | "armrests" | "arm" => &[Armrest],
        "mattress" => &[Mattress],
        "headboard" => &[Headboard],
        "footboard" => &[Footboard],
        "frame" | "bedframe" => &[BedFrame],
        "pillow" | "pillows" => &[Pillow],
        "blanket" => &[Blanket],
        "bowl" => &[Bowl],
        "lid" => &[Lid],
        "tank" => &[Tank],
        "screen" | "display" => &[Screen],
        "bezel" => &[Bezel],
        "stand" => &[Stand],
        "leaf" | "leaves" => &[Leaves],
        "stem" | "branch" | "branches" => &[Stem],
        "pot" => &[Pot],
        _ => &[],
    }
}

impl AttributeMatcher {
    /// Interprets an attribute phrase: named categories restrict, named parts select, and an
    /// affordance verb selects whole objects of the categories that afford it.
    pub fn parse(phrase: &str) -> Self {
        let words: Vec<String> = phrase
            .to_lowercase()
            .split(|c: char| !c.is_alphanumeric())
            .filter(|w| !w.is_empty())
            .map(str::to_string)
            .collect();
        let mut categories = Vec::new();
        let mut parts = Vec::new();
        for w in &words {
            categories.extend_from_slice(category_word(w));
            parts.extend_from_slice(part_word(w));
        }
        if categories.is_empty() && parts.is_empty() {
            for w in &words {
                categories.extend_from_slice(affordance_categories(w));
            }
        }
        categories.dedup();
        parts.dedup();
        Self { categories, parts }
    }

    /// True when a surface of `category` / `part` is what the phrase denotes.
    pub fn matches(&self, category: Category, part: Option<PartKind>) -> bool {
        if self.categories.is_empty() && self.parts.is_empty() {
            return false;
        }
        let category_ok = self.categories.is_empty() || self.categories.contains(&category);
        let part_ok = self.parts.is_empty() || part.is_some_and(|p| self.parts.contains(&p));
        category_ok && part_ok
    }
}

/// Perfect perception run through the paper's patch pyramid: at level k the frame is cut into
/// 4^(k-1) equal patches, a patch scores `min(1, coverage / SATURATION)` where `coverage` is the
/// share of its pixels whose ground-truth surface the attribute denotes, and a pixel's score is
/// the average (or max) over levels of its patches' scores. So a glimpse of a backrest lights
/// its whole neighbourhood, as CLIP's patch scores do, but without CLIP's mistakes.
#[derive(Clone, Debug)]
pub struct PrivilegedOracleScorer {
    matchers: Vec<AttributeMatcher>,
    levels: usize,
    max_over_levels: bool,
}

/// Patch coverage at which the oracle's patch score saturates at 1.
pub const SATURATION: f32 = 0.1;

impl Default for PrivilegedOracleScorer {
    fn default() -> Self {
        Self::new(3, false)
    }
}

impl PrivilegedOracleScorer {
    /// An oracle over `levels` pyramid levels (at least 1), averaging levels unless
    /// `max_over_levels`.
    pub fn new(levels: usize, max_over_levels: bool) -> Self {
        Self {
            matchers: Vec::new(),
            levels: levels.max(1),
            max_over_levels,
        }
    }
}

impl PrivilegedScorer for PrivilegedOracleScorer {
    fn name(&self) -> &str {
        "oracle"
    }

    fn set_attributes(&mut self, attributes: &AttributeSet) -> Result<(), PerceptionError> {
        self.matchers = attributes
            .channels()
            .into_iter()
            .map(AttributeMatcher::parse)
            .collect();
        Ok(())
    }

    fn score(
        &mut self,
        observation: &Observation,
        truth: &FrameTruth<'_>,
    ) -> Result<ScoreOutput, PerceptionError> {
        if self.matchers.is_empty() {
            return Err(PerceptionError::NoAttributes);
        }
        let (w, h) = (
            observation.intrinsics.width as usize,
            observation.intrinsics.height as usize,
        );
        if truth.instance_mask.len() != w * h || truth.part_mask.len() != w * h {
            return Err(PerceptionError::BadFrame(format!(
                "label masks have {} pixels but the image has {}",
                truth.instance_mask.len(),
                w * h
            )));
        }
        // Decide each (instance, part) pair once per frame, through a lookup table, not per pixel.
        let parts = PartKind::ALL.len() + 1;
        let instances = truth.categories.len();
        let channels = self.matchers.len();
        let mut pyramid: Vec<Vec<Vec<f32>>> = (0..self.levels)
            .map(|k| vec![vec![0.0; channels]; 1 << (2 * k)])
            .collect();
        let mut table = vec![false; instances * parts];
        // Integral image of the match mask: any patch's hit count in four lookups.
        let mut integral = vec![0u32; (w + 1) * (h + 1)];
        for (c, matcher) in self.matchers.iter().enumerate() {
            for (id, category) in truth.categories.iter().enumerate() {
                let Some(category) = *category else { continue };
                for p in 0..parts {
                    table[id * parts + p] = matcher
                        .matches(category, u16::try_from(p).ok().and_then(PartKind::from_id));
                }
            }
            for v in 0..h {
                let mut row_sum = 0u32;
                for u in 0..w {
                    let i = v * w + u;
                    let (inst, part) = (
                        usize::from(truth.instance_mask[i]),
                        usize::from(truth.part_mask[i]),
                    );
                    let hit =
                        inst != 0 && inst < instances && part < parts && table[inst * parts + part];
                    row_sum += u32::from(hit);
                    integral[(v + 1) * (w + 1) + u + 1] = integral[v * (w + 1) + u + 1] + row_sum;
                }
            }
            let count = |r0: usize, r1: usize, c0: usize, c1: usize| {
                integral[r1 * (w + 1) + c1] + integral[r0 * (w + 1) + c0]
                    - integral[r0 * (w + 1) + c1]
                    - integral[r1 * (w + 1) + c0]
            };
            for (k, level) in pyramid.iter_mut().enumerate() {
                let n = 1usize << k;
                for row in 0..n {
                    for col in 0..n {
                        let (r0, r1, c0, c1) = patch_bounds(w, h, n, row, col);
                        let area = (r1 - r0) * (c1 - c0);
                        level[row * n + col][c] = if area == 0 {
                            0.0
                        } else {
                            (count(r0, r1, c0, c1) as f32 / area as f32 / SATURATION).min(1.0)
                        };
                    }
                }
            }
        }
        let mode = if self.max_over_levels {
            LevelAggregation::Max
        } else {
            LevelAggregation::Average
        };
        let image = Pyramid::new(w, h, self.levels).aggregate(&pyramid, channels, mode);
        Ok(ScoreOutput {
            image,
            pyramid: Some(pyramid),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Category::*;
    use gamap_sim::scene::Scene;

    /// A one-chair scene and a `w × h` frame whose pixels with `hits[i]` show that chair's `part`.
    fn frame(
        w: usize,
        h: usize,
        part: PartKind,
        hits: &[bool],
    ) -> (Scene, Vec<u16>, Vec<u16>, Observation) {
        use gamap_sim::scene::{Material, Shape, Texture};
        use gamap_task::geometry::{Intrinsics, Pose2};
        use nalgebra::{Isometry3, Point2, Vector3};
        let mut scene = Scene::new(Point2::new(0.0, 0.0), Point2::new(1.0, 1.0), 2.5);
        let id = scene.add_instance(Chair, None, Point2::new(0.5, 0.5), 0.0);
        scene.add_primitive(
            id,
            part,
            Shape::Box {
                half_extents: Vector3::new(0.1, 0.1, 0.1),
            },
            Isometry3::identity(),
            Material::new(Texture::Wood, [0.5, 0.4, 0.3], 1),
        );
        let instance = hits.iter().map(|&b| if b { id.0 } else { 0 }).collect();
        let parts = hits
            .iter()
            .map(|&b| if b { part.id() } else { 0 })
            .collect();
        let obs = Observation {
            step: 0,
            rgb: vec![0; w * h * 3],
            depth: vec![1.0; w * h],
            depth_clip: None,
            intrinsics: Intrinsics::from_hfov(w as u32, h as u32, 1.0),
            pose: Pose2::new(0.0, 0.0, 0.0),
            world_from_camera: Isometry3::identity(),
        };
        (scene, instance, parts, obs)
    }

    #[test]
    fn patch_pyramid_averages_levels_as_the_paper_does() {
        // A 8×8 frame whose top-left 2×2 pixels show a chair backrest.
        let (w, h) = (8usize, 8usize);
        let hits: Vec<bool> = (0..w * h).map(|i| i % w < 2 && i / w < 2).collect();
        let (scene, instance, part, obs) = frame(w, h, PartKind::Backrest, &hits);
        let categories = scene.instance_categories();
        let truth = FrameTruth {
            instance_mask: &instance,
            part_mask: &part,
            categories: &categories,
        };
        let mut oracle = PrivilegedOracleScorer::new(3, false);
        let attrs = AttributeSet::curated(Chair, 0, 2).unwrap(); // chair backrest, chair seat
        oracle.set_attributes(&attrs).unwrap();
        let out = oracle.score(&obs, &truth).unwrap();
        // Coverage: level 1: 4/64 → 0.625; level 2 (4×4 patches): 4/16 → 1; level 3 (2×2): 1.
        let expect_tl = (0.625 + 1.0 + 1.0) / 3.0;
        assert!((out.image.at(0, 0) - expect_tl).abs() < 1e-6);
        // A pixel in the top-left level-2 patch but outside the level-3 patch: (0.625 + 1) / 3.
        assert!((out.image.at(0, 2 * w + 2) - (0.625 + 1.0) / 3.0).abs() < 1e-6);
        // Far corner: only level 1 contributes.
        assert!((out.image.at(0, w * h - 1) - 0.625 / 3.0).abs() < 1e-6);
        // The seat channel sees nothing.
        assert!(out.image.channel(1).iter().all(|s| *s == 0.0));
        let pyramid = out.pyramid.unwrap();
        assert_eq!(
            pyramid.iter().map(Vec::len).collect::<Vec<_>>(),
            vec![1, 4, 16]
        );
        // Max over levels instead of the average.
        let mut max = PrivilegedOracleScorer::new(3, true);
        max.set_attributes(&attrs).unwrap();
        let out = max.score(&obs, &truth).unwrap();
        assert_eq!(out.image.at(0, w * h - 1), 0.625);
        assert_eq!(out.image.at(0, 0), 1.0);
    }

    #[test]
    fn odd_frame_sizes_match_a_brute_force_pyramid() {
        use gamap_task::rng::SimRng;
        let (w, h) = (13usize, 7usize);
        let mut rng = SimRng::new(4);
        let hits: Vec<bool> = (0..w * h).map(|_| rng.chance(0.3)).collect();
        let (scene, instance, part, obs) = frame(w, h, PartKind::Seat, &hits);
        let categories = scene.instance_categories();
        let truth = FrameTruth {
            instance_mask: &instance,
            part_mask: &part,
            categories: &categories,
        };
        let mut oracle = PrivilegedOracleScorer::new(4, false);
        oracle
            .set_attributes(&AttributeSet::curated(Chair, 0, 2).unwrap())
            .unwrap();
        let out = oracle.score(&obs, &truth).unwrap();
        for v in 0..h {
            for u in 0..w {
                let mut sum = 0.0;
                for k in 0..4 {
                    let n = 1usize << k;
                    let (r0, r1, c0, c1) = (0..n)
                        .flat_map(|r| (0..n).map(move |c| (r, c)))
                        .map(|(r, c)| patch_bounds(w, h, n, r, c))
                        .find(|&(r0, r1, c0, c1)| (r0..r1).contains(&v) && (c0..c1).contains(&u))
                        .unwrap();
                    let count = (r0..r1)
                        .flat_map(|y| (c0..c1).map(move |x| (y, x)))
                        .filter(|&(y, x)| hits[y * w + x])
                        .count();
                    let area = (r1 - r0) * (c1 - c0);
                    sum += (count as f32 / area as f32 / SATURATION).min(1.0);
                }
                // Channel 1 is "chair seat".
                assert!(
                    (out.image.at(1, v * w + u) - sum / 4.0).abs() < 1e-6,
                    "pixel ({u},{v})"
                );
            }
        }
    }

    #[test]
    fn phrases_select_the_surfaces_a_person_would() {
        let m = AttributeMatcher::parse("chair backrest");
        assert!(m.matches(Chair, Some(PartKind::Backrest)));
        assert!(!m.matches(Sofa, Some(PartKind::BackCushion)));
        assert!(!m.matches(Chair, Some(PartKind::Seat)));
        let m = AttributeMatcher::parse("sitting");
        assert!(m.matches(Sofa, Some(PartKind::Armrest)));
        assert!(m.matches(Chair, Some(PartKind::Leg)));
        assert!(!m.matches(Table, Some(PartKind::Tabletop)));
        let m = AttributeMatcher::parse("sofa backrest");
        assert!(m.matches(Sofa, Some(PartKind::BackCushion)));
        let m = AttributeMatcher::parse("leaves");
        assert!(m.matches(Plant, Some(PartKind::Leaves)));
        assert!(!AttributeMatcher::parse("quantum flux").matches(Chair, None));
    }
}
