//! The panel driven headlessly with egui_kittest, through AccessKit labels as a user would:
//! edit an attribute, change L, run an episode and see its outcome row; an unreachable LLM;
//! Pause/Step; A/B against an eval folder; a saved config through `gamap run --config`.

use std::path::PathBuf;
use std::sync::Arc;

use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use gamap::attributes::AttributeListConfig;
use gamap::config::{Config, DetectorKind};
use gamap::eval::results::ResultsFile;
use gamap::eval::runner::run_episode;
use gamap::perception::PerceptionBackend;
use gamap::sim::episode::load_split;
use gamap::ui::state::Side;
use gamap::ui::{PanelOptions, PanelState, RecordTo};

/// A short val-mini episode (a chair close to the start), so each run takes seconds.
const EPISODE: &str = "1000-0";

fn oracle_config() -> Config {
    let mut c = Config::default();
    c.perception.backend = PerceptionBackend::Oracle;
    c.detector.kind = DetectorKind::Oracle;
    c
}

fn tempdir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gamap-ui-panel-{}-{name}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub(crate) fn harness(
    config: Config,
    eval_dir: Option<PathBuf>,
    record: RecordTo,
) -> Harness<'static, PanelState> {
    let state = PanelState::new(
        PanelOptions {
            config,
            split: "val-mini".into(),
            dataset: None,
            scenes: Default::default(),
            eval_dir,
            episode: Some(EPISODE.into()),
            record,
            open_at_decisive: false,
        },
        Arc::new(|| {}),
    )
    .expect("the panel starts");
    let mut h = Harness::builder()
        .with_size([1600.0, 2400.0])
        .build_ui_state(|ui, s: &mut PanelState| s.ui(ui), state);
    h.run_ok();
    h
}

/// Replaces the text of the field labelled `label`.
pub(crate) fn retype(h: &mut Harness<'_, PanelState>, label: &str, text: &str) {
    h.get_by_label(label).focus();
    h.run_ok();
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.get_by_label(label).type_text(text);
    h.run_ok();
}

fn wait(h: &mut Harness<'_, PanelState>) {
    h.state_mut().wait_idle();
    h.run_ok();
}

#[test]
fn edit_attribute_change_l_run_and_see_the_outcome_row() {
    let recordings = tempdir("recordings");
    let mut h = harness(oracle_config(), None, RecordTo::Folder(recordings.clone()));
    let set = load_split("val-mini").unwrap();
    let episode = set.episode(EPISODE).unwrap();
    assert_eq!(episode.object_category, "chair");
    h.get_by_label("provenance: curated default");

    retype(&mut h, "geometric 1", "chair back");
    assert_eq!(
        h.state().attributes.current_set().unwrap().geometric[0],
        "chair back"
    );
    h.get_by_label("provenance: edited by hand");
    assert_eq!(
        h.get_by_label("geometric 1").value().as_deref(),
        Some("chair back")
    );

    h.get_by_label("L = 2").click();
    h.run_ok();
    assert_eq!(h.state().config.perception.levels, 2);

    h.get_by_label("Run").click();
    h.run_ok();
    wait(&mut h);

    // What the panel should have run, built by hand: the oracle config with L = 2 and the
    // edited chair lists given in the config.
    let mut expected = oracle_config();
    expected.perception.levels = 2;
    expected.attributes.sets = vec![AttributeListConfig {
        target: "chair".into(),
        affordances: vec!["sitting".into()],
        geometric: vec!["chair back".into(), "chair seat".into(), "chair leg".into()],
    }];
    let direct = run_episode(&expected, &set, episode, None).unwrap().record;

    let row = h.state().runs.rows[0].clone();
    assert_eq!(row.side, Side::Single);
    assert_eq!(row.config_hash, expected.hash());
    assert_eq!(
        row.channels,
        ["sitting", "chair back", "chair seat", "chair leg"]
    );
    let got = row.record.clone().expect("the run finished with a record");
    assert!(got.same_result(&direct), "panel {got:?}\ndirect {direct:?}");
    // The outcome row is on screen, and the run's recording was written.
    h.get_by_label(&row.outcome_text());
    assert!(row.outcome_text().starts_with("1000-0: "));
    let rrd = PathBuf::from(row.recording.clone().expect("recorded"));
    assert!(rrd.starts_with(&recordings) && rrd.is_file(), "{rrd:?}");
    assert!(std::fs::metadata(&rrd).unwrap().len() > 10_000);

    // Saved from the panel, the config runs unchanged through the binary.
    let cfg = recordings.join("panel.toml");
    h.state_mut().config_path = cfg.display().to_string();
    h.get_by_label("Save config").click();
    h.run_ok();
    assert_eq!(Config::load(&cfg).unwrap(), expected);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gamap"))
        .args(["run", "--episode", EPISODE, "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let want = format!("success={} SPL={:.3}", got.metrics.success, got.metrics.spl);
    assert!(stdout.contains(&want), "{want} not in {stdout}");
    assert!(
        stdout.contains(&format!("steps={} ", got.metrics.steps)),
        "{stdout}"
    );
}

#[test]
fn run_records_to_a_folder_when_no_viewer_answers_and_says_why() {
    // The default set-up on a machine whose spawned viewer exited (its log's last line is
    // what this machine kind's viewer says without a GPU): Run still runs, into the folder.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let dir = tempdir("no-viewer");
    let fallback = dir.join("recordings");
    let log = dir.join("viewer.log");
    std::fs::write(
        &log,
        "starting\napp creation error: Adapter does not support drawing to texture format R32Float\n\n",
    )
    .unwrap();
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let mut h = harness(
        oracle_config(),
        None,
        RecordTo::ViewerOrFolder {
            url: url.clone(),
            fallback: fallback.clone(),
            viewer_log: Some(log),
            web_page: None,
        },
    );
    h.get_by_label("Run").click();
    h.run_ok();
    wait(&mut h);
    let row = h.state().runs.rows[0].clone();
    assert!(
        row.record.is_some(),
        "the run finished: {}",
        row.outcome_text()
    );
    let shown = row
        .recording
        .clone()
        .expect("the row says where the run went");
    let rrd = std::fs::read_dir(&fallback)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "rrd"))
        .expect("a recording in the fallback folder");
    assert!(std::fs::metadata(&rrd).unwrap().len() > 10_000);
    assert!(shown.starts_with(&rrd.display().to_string()), "{shown}");
    assert!(
        shown.contains(&format!("no viewer answers at {url}")),
        "{shown}"
    );
    assert!(
        shown.contains("the viewer said: app creation error: Adapter does not support"),
        "{shown}"
    );
    assert!(
        shown.contains(&format!("open it with `rerun {}`", rrd.display())),
        "{shown}"
    );
}

#[test]
fn unreachable_llm_shows_the_error_and_keeps_the_list() {
    // A port nobody listens on: bind, note it, close.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut config = oracle_config();
    config.llm.base_url = format!("http://127.0.0.1:{port}/v1");
    config.llm.model = "test-model".into();
    config.llm.api_key_env = "GAMAP_UI_TEST_NO_KEY".into();
    config.llm.retries = 0;
    config.llm.connect_timeout_s = 2.0;
    config.llm.timeout_s = 5.0;
    config.llm.cache_dir = Some(tempdir("llm-cache"));
    let mut h = harness(config, None, RecordTo::Off);
    let before = h.state().attributes.current_set().cloned().unwrap();

    h.get_by_label("Ask the LLM again").click();
    h.step();
    h.state_mut().wait_llm();
    h.run_ok();

    let error = h.get_by_label_contains("LLM error: cannot reach the LLM server");
    assert!(error.value().unwrap().contains(&port.to_string()));
    assert_eq!(h.state().attributes.current_set(), Some(&before));
    assert_eq!(
        h.get_by_label("geometric 1").value(),
        Some(before.geometric[0].clone())
    );
    h.get_by_label("provenance: curated default");
}

#[test]
fn step_pause_and_cancel() {
    let mut h = harness(oracle_config(), None, RecordTo::Off);
    h.get_by_label("Step").click();
    h.run_ok();
    let first = h.state_mut().wait_step().expect("a first step");
    assert_eq!(first.step, 0);
    assert!(h.state().runs.paused());
    h.get_by_label("Step").click();
    h.run_ok();
    let second = h.state_mut().wait_step().expect("a second step");
    assert_eq!((second.run_id, second.step), (first.run_id, 1));
    h.run_ok();
    let status = h.get_by_label_contains("status: run 1");
    let text = status.value().unwrap();
    assert!(
        text.contains("step 1") && text.contains("privileged ground truth"),
        "{text}"
    );
    assert!(text.contains("[paused]"), "{text}");
    h.get_by_label("Cancel").click();
    h.run_ok();
    wait(&mut h);
    let row = &h.state().runs.rows[0];
    assert_eq!(row.error.as_deref(), Some("cancelled"));
    assert!(row.record.is_none());
}

#[test]
fn ab_compares_an_eval_baseline_with_the_edited_config() {
    // An eval folder holding the baseline's result of the first two val-mini episodes.
    let set = load_split("val-mini").unwrap();
    let baseline = oracle_config();
    let eval = tempdir("eval");
    std::fs::write(eval.join("config.toml"), baseline.to_toml()).unwrap();
    let results = ResultsFile::open(&eval).unwrap();
    let episodes: Vec<_> = set.episodes.iter().take(2).collect();
    assert_eq!(episodes[0].episode_id, EPISODE);
    let mut before = Vec::new();
    for e in &episodes {
        let r = run_episode(&baseline, &set, e, None).unwrap().record;
        results.append(&r).unwrap();
        before.push(r);
    }
    let mut h = harness(oracle_config(), Some(eval.clone()), RecordTo::Off);
    assert_eq!(h.state().baseline.hash(), baseline.hash());
    h.get_by_label("L = 1").click();
    h.state_mut().runs.ab_count = 2;
    h.run_ok();
    h.get_by_label("Run A/B").click();
    h.run_ok();
    wait(&mut h);

    let mut edited = baseline.clone();
    edited.perception.levels = 1;
    let lines = h.state().runs.ab_lines();
    assert_eq!(lines.len(), 2);
    // Only the B side ran: A came from the eval (same config hash).
    assert!(h.state().runs.rows.iter().all(|r| r.side == Side::After));
    for (line, (e, b)) in lines.iter().zip(episodes.iter().zip(&before)) {
        let after = run_episode(&edited, &set, e, None).unwrap().record;
        assert_eq!(line.episode_id, e.episode_id);
        let yes = |s: bool| if s { "yes" } else { "no" }.to_string();
        assert_eq!(
            line.success,
            [yes(b.metrics.success), yes(after.metrics.success)]
        );
        assert_eq!(
            line.steps,
            [b.metrics.steps.to_string(), after.metrics.steps.to_string()]
        );
        assert_eq!(
            line.spl,
            [
                format!("{:.3}", b.metrics.spl),
                format!("{:.3}", after.metrics.spl)
            ]
        );
        // The table shows the same cells, A / B.
        let cell = format!("{} / {}", line.steps[0], line.steps[1]);
        assert!(h.query_all_by_label(&cell).count() >= 1, "{cell}");
    }
}

/// GPT-4-style answers to the paper's two questions, picked by the question asked.
fn answers(request: &crate::support::http::Request, _: usize) -> crate::support::http::Reply {
    let body: serde_json::Value = serde_json::from_slice(&request.body).expect("JSON request");
    let question = body["messages"][1]["content"].as_str().unwrap_or_default();
    let content = if question.contains("affordance") {
        "1. **Sitting**: a chair holds a seated person."
    } else if question.contains("Name only parts you can see.") {
        "1. **Backrest** - upright support.\n2. **Seat** - flat surface.\n3. **Legs** - four supports."
    } else {
        "1. **Seat** - flat surface.\n2. **Armrest** - for the arms.\n3. **Legs** - four supports."
    };
    crate::support::http::Reply::json(&serde_json::json!({
        "id": "chatcmpl-1",
        "object": "chat.completion",
        "model": "test-model-0613",
        "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}]
    }))
}

#[test]
fn ask_the_llm_with_edited_prompts_and_the_saved_config_finds_the_answer() {
    use gamap::attributes::{CacheMode, Provenance, resolve};
    let server = crate::support::http::Server::start(answers);
    let dir = tempdir("llm-ok");
    let mut config = oracle_config();
    config.attributes.source = gamap::attributes::AttributeSource::Llm;
    config.llm.base_url = format!("{}/v1", server.url());
    config.llm.model = "test-model".into();
    config.llm.api_key_env = "GAMAP_UI_TEST_NO_KEY".into();
    config.llm.cache_dir = Some(dir.join("cache"));
    config.llm.timeout_s = 5.0;
    let mut h = harness(config, None, RecordTo::Off);
    // Nothing cached yet: no set, and the note says to ask the LLM.
    assert!(h.state().attributes.current_set().is_none());
    assert!(
        h.state().message.contains("Ask the LLM again"),
        "{}",
        h.state().message
    );
    h.state_mut()
        .attributes
        .prompts
        .geometric
        .push_str(" Name only parts you can see.");

    h.get_by_label("Ask the LLM again").click();
    h.step();
    h.state_mut().wait_llm();
    h.run_ok();
    h.get_by_label("provenance: LLM (test-model-0613)");
    assert_eq!(
        h.get_by_label("geometric 1").value().as_deref(),
        Some("backrest")
    );
    let set = h.state().attributes.current_set().cloned().unwrap();
    assert_eq!(
        (set.affordances.clone(), set.geometric.clone()),
        (
            vec!["sitting".to_string()],
            vec!["backrest".to_string(), "seat".into(), "legs".into()]
        )
    );
    let requests = server.requests();
    assert_eq!(requests.len(), 2);
    assert!(requests[1].text().contains("Name only parts you can see."));
    // The preview scores the answer's channels.
    h.state_mut().wait_preview();
    assert_eq!(
        h.state().preview.view.as_ref().unwrap().channels,
        ["sitting", "backrest", "seat", "legs"]
    );

    // Saved, the config names the edited prompts, and resolving it (what `gamap run` does)
    // reads the panel's answer from the cache instead of asking again.
    let cfg = dir.join("llm.toml");
    h.state_mut().save_config(&cfg).unwrap();
    let saved = Config::load(&cfg).unwrap();
    assert!(
        saved.attributes.sets.is_empty(),
        "an LLM answer is not pinned by hand"
    );
    let resolved = resolve(saved.attribute_settings(), "chair", CacheMode::Use).unwrap();
    assert_eq!(resolved.set.channels(), set.channels());
    assert_eq!(
        resolved.set.provenance,
        Provenance::Cache {
            model: "test-model-0613".into()
        }
    );
    assert_eq!(server.requests().len(), 2);

    // The prompt edited back: nothing cached for it, so the set stays and the note says to
    // ask; the answer then re-scores the preview; editing the prompt again to the first
    // version takes its cached answer, and the preview follows.
    let edited = h.state().attributes.prompts.geometric.clone();
    let original = edited.replace(" Name only parts you can see.", "");
    h.state_mut().attributes.prompts.geometric = original.clone();
    h.state_mut().prompts_edited();
    assert!(
        h.state().message.contains("no cached LLM answer"),
        "{}",
        h.state().message
    );
    assert_eq!(
        h.state().attributes.current_set().unwrap().geometric[0],
        "backrest"
    );
    h.get_by_label("Ask the LLM again").click();
    h.step();
    h.state_mut().wait_llm();
    h.state_mut().wait_preview();
    assert_eq!(
        h.state().preview.view.as_ref().unwrap().channels,
        ["sitting", "seat", "armrest", "legs"]
    );
    h.state_mut().attributes.prompts.geometric = edited;
    h.state_mut().prompts_edited();
    h.state_mut().wait_preview();
    assert_eq!(
        h.state().preview.view.as_ref().unwrap().channels,
        ["sitting", "backrest", "seat", "legs"]
    );
    assert_eq!(server.requests().len(), 4);
    h.run_ok();

    // An edit, then "Reset to cached set" brings the cached answer back.
    retype(&mut h, "affordance 1", "perching");
    h.get_by_label("provenance: edited by hand");
    h.get_by_label("Reset to cached set").click();
    h.run_ok();
    h.get_by_label("provenance: cache (LLM test-model-0613)");
    assert_eq!(
        h.get_by_label("affordance 1").value().as_deref(),
        Some("sitting")
    );
}

#[test]
fn a_pending_llm_request_shows_a_spinner_and_keeps_the_window_responsive() {
    // The server holds its answer until the test lets it go: no race with the request.
    let (release, gate) = std::sync::mpsc::channel::<()>();
    let gate = std::sync::Mutex::new(gate);
    let server = crate::support::http::Server::start(move |r, i| {
        gate.lock().unwrap().recv().ok();
        answers(r, i)
    });
    let mut config = oracle_config();
    config.llm.base_url = format!("{}/v1", server.url());
    config.llm.model = "test-model".into();
    config.llm.api_key_env = "GAMAP_UI_TEST_NO_KEY".into();
    config.llm.cache_dir = Some(tempdir("llm-pending"));
    let mut h = harness(config, None, RecordTo::Off);
    h.get_by_label("Ask the LLM again").click();
    h.step();
    h.step();
    assert!(h.state().attributes.llm_busy());
    h.get_by_label_contains("asking http://127.0.0.1");
    assert!(
        h.get_by_label("Ask the LLM again")
            .accesskit_node()
            .is_disabled()
    );
    // The rest of the panel still answers while the request waits.
    h.get_by_label("L = 4").click();
    h.step();
    assert_eq!(h.state().config.perception.levels, 4);
    release.send(()).unwrap();
    release.send(()).unwrap();
    h.state_mut().wait_llm();
    h.run_ok();
    h.get_by_label("provenance: LLM (test-model-0613)");
}
