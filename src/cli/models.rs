//! `gamap models` (list, fetch, locate) and `gamap attrs` (the target's attribute lists).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::{Args, Subcommand};

use gamap::config::Config;

#[derive(Subcommand)]
pub(crate) enum ModelsCommand {
    /// The registry's models and whether each is downloaded and verified.
    List,
    /// Download a model (resumable; verified against pinned sha256 digests).
    Fetch {
        /// Registry name (see `gamap models list`).
        name: String,
        /// Put the files in this folder instead of the user cache.
        #[arg(long, value_name = "DIR")]
        dir: Option<PathBuf>,
    },
    /// Print the folder of a downloaded, verified model.
    Path {
        /// Registry name or model folder.
        name: String,
    },
}

#[derive(Args)]
pub(crate) struct AttrsArgs {
    /// Target object (a goal category such as chair, or any object name when asking an LLM).
    #[arg(long)]
    pub(crate) target: String,
    /// N_a: affordance attributes (default: the config's).
    #[arg(long)]
    pub(crate) na: Option<usize>,
    /// N_g: geometric-part attributes (default: the config's).
    #[arg(long)]
    pub(crate) ng: Option<usize>,
    /// Ask the OpenAI-compatible server at this base URL (e.g. http://127.0.0.1:11434/v1).
    #[arg(long, value_name = "URL")]
    pub(crate) llm: Option<String>,
    /// Model name for the LLM (overrides [llm] model).
    #[arg(long)]
    pub(crate) model: Option<String>,
    /// Folder with system.txt / affordance.txt / geometric.txt replacing the built-in prompts.
    #[arg(long, value_name = "DIR")]
    pub(crate) prompts: Option<PathBuf>,
    /// Ask the LLM even if an answer is cached, and cache nothing.
    #[arg(long)]
    pub(crate) no_cache: bool,
    /// Print JSON (the attribute set, its cache file and notes).
    #[arg(long)]
    pub(crate) json: bool,
    /// Config file (TOML; its [attributes] and [llm] sections apply).
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
}

pub(crate) fn models(cmd: ModelsCommand) -> Result<()> {
    use gamap::models::fetch::{FetchOptions, fetch};
    use gamap::models::{
        BASE_URL_ENV, ModelStatus, Registry, model_status, models_root, resolve_model_dir,
    };
    let registry = Registry::load()?;
    match cmd {
        ModelsCommand::List => {
            let root = models_root();
            for m in &registry.models {
                let status = match root.as_ref().map(|r| model_status(m, &r.join(&m.name))) {
                    Some(ModelStatus::Verified) => "verified".to_string(),
                    Some(ModelStatus::Unverified(why)) => format!("downloaded, unverified ({why})"),
                    Some(ModelStatus::Partial) => "partly downloaded".to_string(),
                    Some(ModelStatus::Missing) | None => "not downloaded".to_string(),
                };
                println!("{:<20} {:<28} {}", m.name, status, m.description);
            }
            match root {
                Some(r) => println!("models folder: {}", r.display()),
                None => println!("models folder: none (set GAMAP_CACHE_DIR or HOME)"),
            }
            Ok(())
        }
        ModelsCommand::Fetch { name, dir } => {
            let options = FetchOptions {
                dir,
                base_url: std::env::var(BASE_URL_ENV).ok(),
                progress: true,
                stall_timeout: None,
            };
            let started = Instant::now();
            let report = fetch(&registry, &name, models_root().as_deref(), &options)?;
            for f in &report.files {
                let how = if f.already_present {
                    "already there".to_string()
                } else if f.resumed_from > 0 {
                    format!(
                        "resumed at {:.1} MB, {:.1} MB downloaded",
                        f.resumed_from as f64 / 1e6,
                        f.downloaded as f64 / 1e6
                    )
                } else {
                    format!("{:.1} MB downloaded", f.downloaded as f64 / 1e6)
                };
                let check = if f.pinned {
                    "verified"
                } else {
                    "NOT verified: no pinned digest"
                };
                println!("{:<16} {how}; sha256 {} ({check})", f.name, f.sha256);
            }
            if report.verified {
                println!(
                    "{} is ready in {} ({:.1} s)",
                    report.model,
                    report.dir.display(),
                    started.elapsed().as_secs_f64()
                );
            } else {
                eprintln!(
                    "warning: {} is downloaded to {} but not verified: check the digests above against the files' pages on the source, pin them (sha256 = \"...\") in a copy of models/registry.toml named by GAMAP_MODELS_REGISTRY, and run this command again; until then use the folder path itself",
                    report.model,
                    report.dir.display()
                );
            }
            Ok(())
        }
        ModelsCommand::Path { name } => {
            println!("{}", resolve_model_dir(&name)?.display());
            Ok(())
        }
    }
}

pub(crate) fn attrs(args: &AttrsArgs) -> Result<()> {
    use gamap::attributes::AttributeSource;
    use gamap::attributes::{CacheMode, Provenance, resolve};
    let mut config = Config::load_or_default(args.config.as_deref())?;
    if let Some(n) = args.na {
        config.attributes.affordances = n;
    }
    if let Some(n) = args.ng {
        config.attributes.geometric = n;
    }
    if let Some(url) = &args.llm {
        config.attributes.source = AttributeSource::Llm;
        config.llm.base_url = url.clone();
    }
    if let Some(model) = &args.model {
        config.llm.model = model.clone();
    }
    if let Some(dir) = &args.prompts {
        config.llm.prompts_dir = Some(dir.clone());
    }
    let mode = if args.no_cache {
        CacheMode::Bypass
    } else {
        CacheMode::Use
    };
    let resolved = resolve(config.attribute_settings(), &args.target, mode)?;
    for note in &resolved.notes {
        eprintln!("note: {note}");
    }
    let set = &resolved.set;
    if args.json {
        let json = serde_json::json!({
            "attributes": set,
            "cache_file": resolved.cache_file,
            "notes": resolved.notes,
        });
        println!("{}", serde_json::to_string_pretty(&json)?);
        return Ok(());
    }
    let origin = match &set.provenance {
        Provenance::CuratedDefault => "curated offline lists".to_string(),
        Provenance::Llm { model } => format!("LLM {model} at {}", config.llm.base_url),
        Provenance::Cache { model } => format!("cached answer of LLM {model}"),
        Provenance::Edited => "edited".to_string(),
    };
    println!("target: {}", set.target);
    println!("source: {origin}");
    println!(
        "affordances ({}): {}",
        set.affordances.len(),
        set.affordances.join(", ")
    );
    println!(
        "geometric parts ({}): {}",
        set.geometric.len(),
        set.geometric.join(", ")
    );
    if let Some(path) = &resolved.cache_file {
        println!("cache file: {}", path.display());
    }
    Ok(())
}
