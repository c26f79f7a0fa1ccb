//! The attributes section: the shown target, the working attribute set of each target, the
//! prompt templates and the LLM request in flight.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc::Receiver;

use crate::Waker;
use crate::attrs;
use crate::error::PanelError;
use gamap_agent::config::Config;
use gamap_perception::attributes::prompts::Prompts;
use gamap_perception::attributes::{
    AttributeListConfig, AttributeSet, AttributeSource, Provenance,
};
use gamap_task::task::Category;

/// The attributes section. Each method that can fail to find a set says why in the sentence it
/// returns (the panel's message line); none changes a set on failure.
pub struct AttributeEditor {
    /// The target whose attributes are shown.
    pub target: Category,
    /// Working attribute sets by target name (what the agent uses for that target).
    pub sets: BTreeMap<String, AttributeSet>,
    /// The three prompt templates as edited.
    pub prompts: Prompts,
    /// The last LLM error (shown in red until the next request).
    pub llm_error: Option<String>,
    /// Path typed for Save/Load attribute set.
    pub path: String,
    /// The LLM request in flight.
    llm_job: Option<Receiver<Result<AttributeSet, String>>>,
}

impl AttributeEditor {
    /// An editor showing `target`, with `prompts`, and no working set yet.
    pub fn new(target: Category, prompts: Prompts) -> AttributeEditor {
        AttributeEditor {
            target,
            sets: BTreeMap::new(),
            prompts,
            llm_error: None,
            path: "ui-attributes.toml".into(),
            llm_job: None,
        }
    }

    /// Takes the hand-given sets of `config` (removed from it) as the working sets, marked
    /// edited, and forgets the rest, so the working sets follow the config just loaded.
    pub fn adopt_config_sets(&mut self, config: &mut Config) {
        self.sets.clear();
        for given in std::mem::take(&mut config.attributes.sets) {
            self.sets.insert(
                given.target.clone(),
                AttributeSet {
                    target: given.target,
                    affordances: given.affordances,
                    geometric: given.geometric,
                    provenance: Provenance::Edited,
                },
            );
        }
    }

    /// Makes sure `target` has a working set, from `config`'s source.
    pub fn ensure_set(&mut self, config: &Config, target: Category) -> Result<(), String> {
        if !self.sets.contains_key(target.name()) {
            let set = attrs::source_set(config, &self.prompts, target)?;
            self.sets.insert(target.name().into(), set);
        }
        Ok(())
    }

    /// Shows `target` (its working set made if missing).
    pub fn show(&mut self, config: &Config, target: Category) -> Result<(), String> {
        self.target = target;
        self.ensure_set(config, target)
    }

    /// The working set of the shown target.
    pub fn current_set(&self) -> Option<&AttributeSet> {
        self.sets.get(self.target.name())
    }

    /// Edits the shown target's set; marks it edited when the edit changed it.
    pub fn edit_set(
        &mut self,
        config: &Config,
        edit: impl FnOnce(&mut AttributeSet),
    ) -> Result<(), String> {
        self.ensure_set(config, self.target)?;
        if let Some(set) = self.sets.get_mut(self.target.name()) {
            let before = set.clone();
            edit(set);
            if *set != before {
                set.provenance = Provenance::Edited;
            }
        }
        Ok(())
    }

    /// Resets the shown target's set to what `config`'s source gives (curated lists or the
    /// cached LLM answer); the edits are dropped.
    pub fn reset_set(&mut self, config: &Config) -> Result<String, String> {
        let set = attrs::source_set(config, &self.prompts, self.target)?;
        self.sets.insert(self.target.name().into(), set);
        Ok(format!("reset the {} attributes", self.target.name()))
    }

    /// After the attribute source, its counts or the LLM settings changed: unedited sets are
    /// taken again from the (new) source; edited ones stay as the user wrote them.
    pub fn refresh(&mut self, config: &Config) -> Result<(), String> {
        self.sets.retain(|_, s| s.provenance == Provenance::Edited);
        self.ensure_set(config, self.target)
    }

    /// After a prompt template changed: under the LLM source, an unedited set is taken again
    /// from the cached answer for the new prompts (so the preview re-scores with it); with no
    /// answer cached for them, the set stays and the sentence says to ask. `None`: nothing to do.
    pub fn prompts_edited(&mut self, config: &Config) -> Option<String> {
        if config.attributes.source != AttributeSource::Llm
            || self
                .current_set()
                .is_some_and(|s| s.provenance == Provenance::Edited)
        {
            return None;
        }
        Some(
            match attrs::source_set(config, &self.prompts, self.target) {
                Ok(set) => {
                    let note = format!(
                        "the edited prompts have a cached answer for {}: using it",
                        set.target
                    );
                    self.sets.insert(set.target.clone(), set);
                    note
                }
                Err(_) => format!(
                    "no cached LLM answer for {} with the edited prompts: press \"Ask the LLM again\" to use them",
                    self.target.name()
                ),
            },
        )
    }

    /// Asks the LLM (on a thread) for the shown target with the edited prompts; `waker` runs
    /// when it answers.
    pub fn ask_llm(&mut self, config: &Config, waker: &Waker) {
        if self.llm_job.is_some() {
            return;
        }
        let (tx, rx) = std::sync::mpsc::channel();
        let (config, prompts, target) = (config.clone(), self.prompts.clone(), self.target);
        let waker = Arc::clone(waker);
        self.llm_error = None;
        let spawned = std::thread::Builder::new()
            .name("gamap-ui-llm".into())
            .spawn(move || {
                tx.send(attrs::ask_llm(&config, &prompts, target)).ok();
                waker();
            });
        match spawned {
            Ok(_) => self.llm_job = Some(rx),
            Err(e) => self.llm_error = Some(format!("could not start the LLM request: {e}")),
        }
    }

    /// Whether an LLM request is in flight.
    pub fn llm_busy(&self) -> bool {
        self.llm_job.is_some()
    }

    /// Takes in the LLM's answer if it came; the sentence to show when it did.
    pub fn poll_llm(&mut self) -> Option<String> {
        let result = self.llm_job.as_ref()?.try_recv().ok()?;
        self.llm_job = None;
        self.apply_llm(result)
    }

    /// Blocks until the LLM request (if any) ends, then applies it (tests, scripts).
    pub fn wait_llm(&mut self) -> Option<String> {
        let rx = self.llm_job.take()?;
        let result = rx
            .recv()
            .unwrap_or_else(|_| Err("the LLM request thread ended without an answer".into()));
        self.apply_llm(result)
    }

    fn apply_llm(&mut self, result: Result<AttributeSet, String>) -> Option<String> {
        match result {
            Ok(set) => {
                self.llm_error = None;
                let note = format!("the LLM answered for {}", set.target);
                self.sets.insert(set.target.clone(), set);
                Some(note)
            }
            // The list stays as it was: a failed request changes nothing.
            Err(e) => {
                self.llm_error = Some(e);
                None
            }
        }
    }

    /// The working sets `source` would not give again (hand edits, or an LLM answer while the
    /// source is the curated lists), as a config's `[[attributes.sets]]`.
    pub fn sets_for_config(&self, source: AttributeSource) -> Vec<AttributeListConfig> {
        self.sets
            .values()
            .filter(|s| !reproduced_by(source, &s.provenance))
            .map(|s| AttributeListConfig {
                target: s.target.clone(),
                affordances: s.affordances.clone(),
                geometric: s.geometric.clone(),
            })
            .collect()
    }

    /// Saves the shown target's attribute set as TOML.
    pub fn save(&self, path: &Path) -> Result<(), PanelError> {
        let set = self
            .current_set()
            .ok_or_else(|| PanelError::refused("no attribute set to save for this target"))?;
        let text = toml::to_string_pretty(set)
            .map_err(|e| PanelError::refused(format!("cannot write the set as TOML: {e}")))?;
        std::fs::write(path, text).map_err(|source| PanelError::File {
            action: "write",
            path: path.to_path_buf(),
            source,
        })
    }

    /// Loads an attribute set from TOML; it becomes its target's working set, marked edited
    /// (a file is a hand-given list), and its target is shown.
    pub fn load(&mut self, path: &Path) -> Result<(), PanelError> {
        let bad = |reason: String| PanelError::AttributeFile {
            path: path.to_path_buf(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|source| PanelError::File {
            action: "read",
            path: path.to_path_buf(),
            source,
        })?;
        let mut set: AttributeSet = toml::from_str(&text).map_err(|e| {
            bad(format!(
                "not an attribute set ({}); save one from the panel to see the format",
                e.to_string().trim()
            ))
        })?;
        let target: Category = set
            .target
            .parse()
            .map_err(|_| bad(format!("unknown target '{}'", set.target)))?;
        if set.is_empty() {
            return Err(bad("the set has no attribute".into()));
        }
        set.target = target.name().into();
        set.provenance = Provenance::Edited;
        self.target = target;
        self.sets.insert(set.target.clone(), set);
        Ok(())
    }
}

/// Whether `source` gives a set of this provenance again by itself (curated lists from the
/// curated source; an LLM answer, cached when it was made, from the LLM source).
fn reproduced_by(source: AttributeSource, provenance: &Provenance) -> bool {
    matches!(
        (source, provenance),
        (AttributeSource::Curated, Provenance::CuratedDefault)
            | (
                AttributeSource::Llm,
                Provenance::Cache { .. } | Provenance::Llm { .. }
            )
    )
}
