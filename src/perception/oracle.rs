//! The *privileged* oracle scorer: perfect perception from the simulator's part and instance
//! labels, matched to the attribute words. It stands in for CLIP until the perception backend
//! exists and stays as the perfect-perception ablation.

use crate::Observation;
use crate::attributes::AttributeSet;
use crate::perception::ScoreImage;
use crate::perception::scorer::{PerceptionError, ScoreOutput, Scorer};
use crate::sim::env::FrameTruth;
use crate::sim::scene::{Category, PartKind};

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

/// Perfect perception: score 1 on pixels whose ground-truth surface the attribute denotes, else 0.
#[derive(Clone, Debug, Default)]
pub struct PrivilegedOracleScorer {
    matchers: Vec<AttributeMatcher>,
}

impl Scorer for PrivilegedOracleScorer {
    fn name(&self) -> &str {
        "oracle"
    }

    fn is_privileged(&self) -> bool {
        true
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
        truth: Option<&FrameTruth<'_>>,
    ) -> Result<ScoreOutput, PerceptionError> {
        if self.matchers.is_empty() {
            return Err(PerceptionError::NoAttributes);
        }
        let truth = truth.ok_or_else(|| PerceptionError::NeedsGroundTruth("oracle".into()))?;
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
        // Decide each (instance, part) pair once per frame, not per pixel.
        let categories: Vec<Category> = truth.scene.instances.iter().map(|i| i.category).collect();
        let mut image = ScoreImage::zeros(self.matchers.len(), w, h);
        for (c, matcher) in self.matchers.iter().enumerate() {
            let mut memo: std::collections::HashMap<(u16, u16), bool> = Default::default();
            let channel = image.channel_mut(c);
            for (i, (&inst, &part)) in truth.instance_mask.iter().zip(truth.part_mask).enumerate() {
                if inst == 0 {
                    continue;
                }
                let hit = *memo.entry((inst, part)).or_insert_with(|| {
                    categories
                        .get(usize::from(inst) - 1)
                        .is_some_and(|cat| matcher.matches(*cat, PartKind::from_id(part)))
                });
                if hit {
                    channel[i] = 1.0;
                }
            }
        }
        Ok(ScoreOutput {
            image,
            pyramid: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Category::*;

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
