//! The paper's three prompts (system, affordance, geometric) as editable templates.
//!
//! The shipped files in `prompts/` are compiled into the binary, so gamap works from any
//! directory; a prompts directory (config `[llm] prompts_dir` or `gamap attrs --prompts DIR`)
//! overrides any of them. Placeholders: `{target}` (the paper's "<target object g_i>") and `{n}`
//! (N_a or N_g).

use std::path::{Path, PathBuf};

/// The shipped system prompt (paper, verbatim).
pub const SYSTEM: &str = include_str!("../../../../prompts/system.txt");
/// The shipped affordance prompt (paper, verbatim, with placeholders).
pub const AFFORDANCE: &str = include_str!("../../../../prompts/affordance.txt");
/// The shipped geometric-part prompt (paper, verbatim, with placeholders).
pub const GEOMETRIC: &str = include_str!("../../../../prompts/geometric.txt");

/// File names inside a prompts directory.
pub const FILES: [&str; 3] = ["system.txt", "affordance.txt", "geometric.txt"];

/// A prompt template or prompts directory that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PromptError {
    /// The directory does not exist or holds none of the three files.
    #[error(
        "prompts directory {0} holds none of system.txt, affordance.txt, geometric.txt; copy them from gamap's prompts/ folder and edit them"
    )]
    EmptyDir(PathBuf),
    /// A template file exists but cannot be read.
    #[error("cannot read prompt template {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A template lacks a placeholder it needs.
    #[error(
        "prompt template {name} has no {placeholder} placeholder; put {placeholder} where the {what} goes"
    )]
    MissingPlaceholder {
        /// Which template (file name or "built-in ...").
        name: String,
        /// `{target}` or `{n}`.
        placeholder: &'static str,
        /// What the placeholder stands for.
        what: &'static str,
    },
}

/// The three templates, as text with placeholders.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Prompts {
    /// System prompt (no placeholders needed).
    pub system: String,
    /// Affordance prompt: `{target}`, `{n}` = N_a.
    pub affordance: String,
    /// Geometric-part prompt: `{target}`, `{n}` = N_g.
    pub geometric: String,
}

/// The prompts of one request pair, placeholders filled in.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RenderedPrompts {
    /// System prompt.
    pub system: String,
    /// Affordance question.
    pub affordance: String,
    /// Geometric-part question.
    pub geometric: String,
}

impl Default for Prompts {
    fn default() -> Self {
        Self::builtin()
    }
}

impl Prompts {
    /// The shipped templates (the paper's prompts).
    pub fn builtin() -> Self {
        Self {
            system: SYSTEM.trim().to_string(),
            affordance: AFFORDANCE.trim().to_string(),
            geometric: GEOMETRIC.trim().to_string(),
        }
    }

    /// The shipped templates, each replaced by `dir/<name>.txt` where that file exists.
    pub fn load(dir: &Path) -> Result<Self, PromptError> {
        let mut prompts = Self::builtin();
        let mut found = 0;
        for (name, slot) in FILES.iter().zip([
            &mut prompts.system,
            &mut prompts.affordance,
            &mut prompts.geometric,
        ]) {
            let path = dir.join(name);
            match std::fs::read_to_string(&path) {
                Ok(text) => {
                    *slot = text.trim().to_string();
                    found += 1;
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => return Err(PromptError::Io { path, source }),
            }
        }
        if found == 0 {
            return Err(PromptError::EmptyDir(dir.to_path_buf()));
        }
        prompts.validate(&dir.display().to_string())?;
        Ok(prompts)
    }

    /// The built-in templates, or those of `dir` when given.
    pub fn from_dir(dir: Option<&Path>) -> Result<Self, PromptError> {
        match dir {
            Some(dir) => Self::load(dir),
            None => Ok(Self::builtin()),
        }
    }

    /// Checks that the question templates have both placeholders; `origin` names where they
    /// came from in the error.
    pub fn validate(&self, origin: &str) -> Result<(), PromptError> {
        for (file, text) in [
            ("affordance.txt", &self.affordance),
            ("geometric.txt", &self.geometric),
        ] {
            for (placeholder, what) in [
                ("{target}", "target object's name"),
                ("{n}", "number of attributes"),
            ] {
                if !text.contains(placeholder) {
                    return Err(PromptError::MissingPlaceholder {
                        name: format!("{origin}/{file}"),
                        placeholder,
                        what,
                    });
                }
            }
        }
        Ok(())
    }

    /// Fills in the placeholders for `target` with N_a and N_g attributes.
    pub fn render(
        &self,
        target: &str,
        n_affordances: usize,
        n_geometric: usize,
    ) -> RenderedPrompts {
        let fill = |t: &str, n: usize| t.replace("{target}", target).replace("{n}", &n.to_string());
        RenderedPrompts {
            system: self.system.replace("{target}", target),
            affordance: fill(&self.affordance, n_affordances),
            geometric: fill(&self.geometric, n_geometric),
        }
    }
}

/// The name of a target as the prompts say it: `tv_monitor` → `tv monitor`.
pub fn spoken_target(target: &str) -> String {
    target.trim().replace('_', " ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_prompts_are_the_papers_verbatim() {
        let r = Prompts::builtin().render("chair", 1, 3);
        assert_eq!(
            r.system,
            "I am a highly intelligent question-answering bot, and I answer questions from a human perspective."
        );
        assert_eq!(
            r.affordance,
            "For the target object chair, please provide 1 affordance attributes that to the most reflect its characteristics."
        );
        assert_eq!(
            r.geometric,
            "Summarize 3 geometric part visual features of the chair which are typically used to identify why it is a chair."
        );
        assert_eq!(spoken_target("tv_monitor"), "tv monitor");
    }

    #[test]
    fn a_directory_overrides_only_the_files_it_has() {
        let dir = std::env::temp_dir().join(format!("gamap-prompts-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("geometric.txt"), "Name {n} parts of a {target}.\n").unwrap();
        let p = Prompts::load(&dir).unwrap();
        assert_eq!(p.geometric, "Name {n} parts of a {target}.");
        assert_eq!(p.affordance, Prompts::builtin().affordance);

        std::fs::write(dir.join("affordance.txt"), "What can one do with it?").unwrap();
        let err = Prompts::load(&dir).unwrap_err().to_string();
        assert!(
            err.contains("affordance.txt") && err.contains("{target}"),
            "{err}"
        );

        let empty = dir.join("empty");
        std::fs::create_dir_all(&empty).unwrap();
        let err = Prompts::load(&empty).unwrap_err().to_string();
        assert!(err.contains("none of system.txt"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
