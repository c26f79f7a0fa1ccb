//! The panel's logic without a window: episode filter, A/B rows, config and attribute-set files,
//! and the config-level attribute override the panel's edits travel through.

use std::collections::BTreeMap;
use std::sync::Arc;

use gamap::attributes::AttributeListConfig;
use gamap::attributes::{AttributeSet, Provenance};
use gamap::config::{Config, DetectorKind};
use gamap::eval::failure::FailureType;
use gamap::eval::results::{EpisodeRecord, ResultsFile};
use gamap::eval::runner::attributes_for;
use gamap::perception::PerceptionBackend;
use gamap::sim::episode::load_split;
use gamap::task::metrics::EpisodeMetrics;
use gamap::ui::state::AbCell;
use gamap::ui::{
    AbRow, EpisodeFilter, OutcomeFilter, PanelError, PanelOptions, PanelState, RecordTo,
};

fn record(
    id: &str,
    success: bool,
    failure: Option<FailureType>,
    spl: f64,
    steps: usize,
) -> EpisodeRecord {
    EpisodeRecord {
        episode_id: id.into(),
        scene_id: "gamap/house-1000".into(),
        category: "chair".into(),
        method: "gamap".into(),
        config_hash: "h".into(),
        seed: 0,
        metrics: EpisodeMetrics {
            steps,
            path_length: 1.0,
            success,
            spl,
            soft_spl: spl,
            dts: 0.0,
            start_distance: 2.0,
            final_distance: 0.0,
            called_stop: true,
        },
        failure,
        seconds: 0.1,
        perception_ms_mean: None,
        step_ms_mean: None,
        decisive: Vec::new(),
        extra: BTreeMap::new(),
    }
}

fn oracle_config() -> Config {
    let mut c = Config::default();
    c.perception.backend = PerceptionBackend::Oracle;
    c.detector.kind = DetectorKind::Oracle;
    c
}

fn panel() -> PanelState {
    PanelState::new(
        PanelOptions {
            config: oracle_config(),
            split: "val-mini".into(),
            dataset: None,
            scenes: Default::default(),
            eval_dir: None,
            episode: None,
            record: RecordTo::Off,
            open_at_decisive: false,
        },
        Arc::new(|| {}),
    )
    .expect("the panel starts on val-mini")
}

#[test]
fn filter_accepts_by_outcome_and_failure_type() {
    let ok = record("a", true, None, 0.8, 10);
    let plan = record("b", false, Some(FailureType::Planning), 0.0, 500);
    let expl = record("c", false, Some(FailureType::Exploration), 0.0, 500);
    let all = EpisodeFilter::default();
    let failed = EpisodeFilter {
        outcome: OutcomeFilter::Failed,
        failure: None,
    };
    let succeeded = EpisodeFilter {
        outcome: OutcomeFilter::Succeeded,
        failure: None,
    };
    let planning = EpisodeFilter {
        outcome: OutcomeFilter::All,
        failure: Some(FailureType::Planning),
    };
    // rows: no record, success, planning failure, exploration failure
    let cases = [None, Some(&ok), Some(&plan), Some(&expl)];
    let got = |f: &EpisodeFilter| cases.map(|r| f.accepts(r));
    assert_eq!(got(&all), [true, true, true, true]);
    assert_eq!(got(&failed), [false, false, true, true]);
    assert_eq!(got(&succeeded), [false, true, false, false]);
    assert_eq!(got(&planning), [false, false, true, false]);
}

#[test]
fn eval_results_filter_the_episode_list_and_become_the_baseline() {
    let dir = tempdir("eval");
    let mut config = oracle_config();
    config.perception.levels = 2;
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("config.toml"), config.to_toml()).unwrap();
    let results = ResultsFile::open(&dir).unwrap();
    let set = load_split("val-mini").unwrap();
    let ids: Vec<String> = set.episodes.iter().map(|e| e.episode_id.clone()).collect();
    results
        .append(&record(&ids[0], true, None, 0.9, 40))
        .unwrap();
    results
        .append(&record(
            &ids[1],
            false,
            Some(FailureType::Detection),
            0.0,
            500,
        ))
        .unwrap();
    results
        .append(&record(
            &ids[2],
            false,
            Some(FailureType::Planning),
            0.0,
            500,
        ))
        .unwrap();

    let mut p = panel();
    p.load_eval(&dir).unwrap();
    assert_eq!(p.config.perception.levels, 2, "the eval's config is loaded");
    assert_eq!(p.baseline.hash(), config.hash());
    let shown = |p: &PanelState| -> Vec<String> {
        p.episodes
            .filtered()
            .iter()
            .map(|e| e.episode_id.clone())
            .collect()
    };
    assert_eq!(shown(&p).len(), set.episodes.len());
    p.episodes.filter.outcome = OutcomeFilter::Failed;
    assert_eq!(shown(&p), vec![ids[1].clone(), ids[2].clone()]);
    p.episodes.filter.failure = Some(FailureType::Planning);
    assert_eq!(shown(&p), vec![ids[2].clone()]);
    // A/B covers `ab_count` filtered episodes from the selected one on.
    p.episodes.filter = EpisodeFilter {
        outcome: OutcomeFilter::Failed,
        failure: None,
    };
    p.select(&ids[1]);
    p.runs.ab_count = 5;
    let ab: Vec<String> = p
        .ab_episodes()
        .iter()
        .map(|e| e.episode_id.clone())
        .collect();
    assert_eq!(ab, vec![ids[1].clone(), ids[2].clone()]);
    // An empty folder explains itself.
    let empty = tempdir("empty-eval");
    std::fs::create_dir_all(&empty).unwrap();
    let err = p.load_eval(&empty).unwrap_err();
    assert!(matches!(err, PanelError::NoResults { .. }), "{err:?}");
    assert!(err.to_string().contains("gamap eval"), "{err}");
}

#[test]
fn ab_lines_put_before_and_after_side_by_side() {
    let mut p = panel();
    p.runs.ab = vec![
        AbRow {
            episode_id: "x".into(),
            before: AbCell::FromEval(Box::new(record(
                "x",
                false,
                Some(FailureType::Exploration),
                0.0,
                500,
            ))),
            after: AbCell::FromEval(Box::new(record("x", true, None, 0.4567, 81))),
        },
        // A run that has not reported yet shows an ellipsis; an unknown run id too.
        AbRow {
            episode_id: "y".into(),
            before: AbCell::FromEval(Box::new(record("y", true, None, 1.0, 12))),
            after: AbCell::Run(999),
        },
    ];
    let lines = p.runs.ab_lines();
    assert_eq!(lines[0].success, ["no".to_string(), "yes".to_string()]);
    assert_eq!(lines[0].spl, ["0.000".to_string(), "0.457".to_string()]);
    assert_eq!(lines[0].steps, ["500".to_string(), "81".to_string()]);
    assert_eq!(
        lines[0].failure,
        ["exploration".to_string(), "none".to_string()]
    );
    assert_eq!(lines[1].success, ["yes".to_string(), "…".to_string()]);
}

#[test]
fn edits_mark_the_set_edited_and_travel_in_the_config() {
    let mut p = panel();
    let target = p.attributes.target;
    let curated = AttributeSet::curated(target, 1, 3).unwrap();
    assert_eq!(p.attributes.current_set(), Some(&curated));
    // No edit, no override: the config stays the plain one (same hash as before the panel).
    assert_eq!(p.effective_config().hash(), oracle_config().hash());
    p.edit_set(|s| {
        s.geometric.swap(0, 1);
        s.affordances.push("perching".into());
    });
    let set = p.attributes.current_set().unwrap().clone();
    assert_eq!(set.provenance, Provenance::Edited);
    assert_eq!(set.geometric[0], curated.geometric[1]);
    let config = p.effective_config();
    assert_eq!(
        config.attributes.sets,
        vec![AttributeListConfig {
            target: target.name().into(),
            affordances: set.affordances.clone(),
            geometric: set.geometric.clone(),
        }]
    );
    // The TOML round trip keeps the override, and the runner's attribute lookup uses it.
    let back = Config::from_toml(&config.to_toml()).unwrap();
    assert_eq!(back, config);
    let episodes = load_split("val-mini").unwrap();
    let episode = episodes
        .episodes
        .iter()
        .find(|e| e.object_category == target.name())
        .unwrap();
    let used = attributes_for(&back, episode).unwrap();
    assert_eq!(used.channels(), set.channels());
    assert_eq!(used.provenance, Provenance::Edited);
    // Other targets keep the curated lists.
    let other = episodes
        .episodes
        .iter()
        .find(|e| e.object_category != target.name())
        .unwrap();
    assert_eq!(
        attributes_for(&back, other).unwrap().provenance,
        Provenance::CuratedDefault
    );
    // Reset drops the edit.
    p.reset_set();
    assert_eq!(p.attributes.current_set(), Some(&curated));
    assert!(p.effective_config().attributes.sets.is_empty());
}

#[test]
fn counts_follow_the_source_unless_edited() {
    let mut p = panel();
    let target = p.attributes.target;
    p.set_counts(2, 4);
    assert_eq!(
        p.attributes.current_set(),
        Some(&AttributeSet::curated(target, 2, 4).unwrap())
    );
    p.edit_set(|s| s.geometric[0] = "frame".into());
    p.set_counts(1, 1);
    let kept = p.attributes.current_set().unwrap();
    assert_eq!(
        (kept.affordances.len(), kept.geometric.len()),
        (2, 4),
        "edited lists stay"
    );
    assert_eq!(kept.geometric[0], "frame");
}

#[test]
fn config_and_attribute_files_round_trip() {
    let dir = tempdir("files");
    let mut p = panel();
    p.edit_set(|s| s.geometric[0] = "seat cushion".into());
    p.attributes.prompts.affordance = format!("{} Be brief.", p.attributes.prompts.affordance);
    p.config.perception.levels = 4;
    let path = dir.join("panel.toml");
    p.save_config(&path).unwrap();
    let saved = Config::load(&path).unwrap();
    assert_eq!(saved.perception.levels, 4);
    assert_eq!(saved.attributes.sets.len(), 1);
    assert_eq!(saved.attributes.sets[0].geometric[0], "seat cushion");
    // Edited prompts are written beside the config and named in it.
    let prompts_dir = saved
        .llm
        .prompts_dir
        .clone()
        .expect("edited prompts are saved");
    let prompts = gamap::attributes::prompts::Prompts::load(&prompts_dir).unwrap();
    assert_eq!(prompts, p.attributes.prompts);

    let mut q = panel();
    q.load_config(&path).unwrap();
    assert_eq!(q.effective_config(), saved);
    assert_eq!(q.attributes.prompts, p.attributes.prompts);

    let attrs = dir.join("set.toml");
    p.save_attributes(&attrs).unwrap();
    let mut r = panel();
    r.load_attributes(&attrs).unwrap();
    assert_eq!(r.attributes.current_set(), p.attributes.current_set());
    std::fs::write(&attrs, "target = \"chair\"\nnonsense = 3\n").unwrap();
    let err = r.load_attributes(&attrs).unwrap_err();
    assert!(matches!(err, PanelError::AttributeFile { .. }), "{err:?}");
    assert!(err.to_string().contains("not an attribute set"), "{err}");
    // A failed load changes nothing.
    assert_eq!(r.attributes.current_set(), p.attributes.current_set());
}

fn tempdir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("gamap-ui-state-{}-{name}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    dir
}

#[test]
fn a_viewer_url_nobody_listens_on_is_refused_before_the_run() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let err = gamap::viz::viewer::viewer_reachable(&url).unwrap_err();
    assert!(err.contains(&url) && err.contains("--record-dir"), "{err}");
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    gamap::viz::viewer::viewer_reachable(&format!("rerun+http://127.0.0.1:{port}/proxy")).unwrap();
    assert!(gamap::viz::viewer::viewer_reachable("rerun+http://no port here/proxy").is_err());
}

#[test]
fn an_llm_answer_the_curated_source_cannot_give_again_is_pinned() {
    let mut p = panel();
    let target = p.attributes.target;
    let answer = AttributeSet {
        target: target.name().into(),
        affordances: vec!["resting".into()],
        geometric: vec!["frame".into()],
        provenance: Provenance::Llm { model: "m".into() },
    };
    p.attributes
        .sets
        .insert(target.name().into(), answer.clone());
    // Curated source: the answer must travel in the config.
    let config = p.effective_config();
    assert_eq!(config.attributes.sets.len(), 1);
    assert_eq!(config.attributes.sets[0].geometric, answer.geometric);
    // LLM source: the cache gives it again, nothing is pinned.
    p.config.attributes.source = gamap::attributes::AttributeSource::Llm;
    assert!(p.effective_config().attributes.sets.is_empty());
    // Switching back to curated and refreshing takes the curated lists again.
    p.config.attributes.source = gamap::attributes::AttributeSource::Curated;
    p.refresh_sets();
    assert_eq!(
        p.attributes.current_set(),
        Some(&AttributeSet::curated(target, 1, 3).unwrap())
    );
}

#[test]
fn an_out_of_range_edit_is_refused_with_the_config_files_sentence_before_the_run() {
    let mut p = panel();
    p.config.perception.levels = 9;
    let err = p.run_selected().unwrap_err();
    assert!(matches!(err, PanelError::Range(_)), "{err:?}");
    assert_eq!(
        err.to_string(),
        "[perception] levels = 9 is out of range: use 1 to 4 (the default is 3)"
    );
    assert!(p.runs.rows.is_empty(), "a refused run is not started");
    p.config.perception.levels = 2;
    p.config.policy.inspect_distance_m = -3.0;
    let err = p.run_selected().unwrap_err();
    assert!(
        err.to_string()
            .starts_with("[policy] inspect_distance_m = -3 is out of range"),
        "{err}"
    );
}

#[test]
fn refusals_are_typed_and_name_what_to_do() {
    use gamap::ui::preview::FrameChoice;
    let mut p = panel();
    p.episodes.selected = None;
    let err = p.run_selected().unwrap_err();
    assert!(matches!(err, PanelError::NoEpisodeSelected), "{err:?}");
    assert!(matches!(
        p.step().unwrap_err(),
        PanelError::NoEpisodeSelected
    ));
    let stale = FrameChoice::Step {
        run_id: 99,
        step: 0,
    };
    let err = p.preview_source(&stale).err().unwrap();
    assert!(matches!(err, PanelError::UnknownRun(99)), "{err:?}");
    assert_eq!(err.to_string(), "run 99 is not in the panel's history");
    let err = p.load_split("no-such-split").unwrap_err();
    assert!(matches!(err, PanelError::Episodes(_)), "{err:?}");
    let missing = std::env::temp_dir().join("gamap-no-such-config-dir/c.toml");
    assert!(matches!(
        p.load_config(&missing).unwrap_err(),
        PanelError::Config(_)
    ));
    assert!(p.runs.rows.is_empty());
}
