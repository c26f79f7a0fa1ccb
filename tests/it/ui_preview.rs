//! The panel's live preview, driven with egui_kittest: an edited attribute changes its own heat
//! map and no other; a slow answer to an older edit never replaces a newer one; the step slider
//! shows the frame of that step; compare, image files and "Run from here".

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use gamap::attributes::{AttributeSet, Provenance};
use gamap::config::{Config, DetectorKind};
use gamap::perception::{PerceptionBackend, Scorer};
use gamap::sim::env::Simulator;
use gamap::sim::episode::load_split;
use gamap::ui::preview::{FrameChoice, heat_picture};
use gamap::ui::{PanelState, RecordTo};

use crate::ui_panel::retype;

/// The val-mini episode the panel tests use (a chair near the start: its runs take seconds).
const EPISODE: &str = "1000-0";

/// The panel tests' harness on the default config (sim-clip perception), nothing recorded.
fn harness(config: Config) -> Harness<'static, PanelState> {
    crate::ui_panel::harness(config, None, RecordTo::Off)
}

/// Waits for the preview of the current edits and draws it.
fn wait_preview(h: &mut Harness<'_, PanelState>) {
    // A frame first, so a click or key press just queued takes effect.
    h.run_ok();
    h.state_mut().wait_preview();
    h.run_ok();
    assert_eq!(h.state().preview.error, None);
}

/// The patch scorer's heat maps of the shown preview, one per channel.
fn heat_maps(h: &Harness<'_, PanelState>) -> Vec<Vec<u8>> {
    let view = h.state().preview.view.as_ref().expect("a preview");
    assert_eq!(view.scorers[0].scorer, "patch");
    view.scorers[0].heat.iter().map(|p| p.rgb.clone()).collect()
}

/// The start view of the episode, rendered by the simulator, scored by the patch scorer
/// through the `Scorer` interface: what the preview must show for these channels.
fn direct_heat_maps(config: &Config, affordances: &[&str], geometric: &[&str]) -> Vec<Vec<u8>> {
    let set = load_split("val-mini").unwrap();
    let episode = set.episode(EPISODE).unwrap();
    let mut sim = Simulator::for_scene(&episode.scene_id, config.sim.clone()).unwrap();
    let obs = sim.reset(&set, episode).unwrap();
    let mut scorer = gamap::perception::PatchScorer::new(
        gamap::perception::clip_model(&config.perception).unwrap(),
        config.perception.levels,
        config.perception.level_aggregation,
    );
    scorer
        .set_attributes(&AttributeSet {
            target: "chair".into(),
            affordances: affordances.iter().map(|s| s.to_string()).collect(),
            geometric: geometric.iter().map(|s| s.to_string()).collect(),
            provenance: Provenance::Edited,
        })
        .unwrap();
    let out = scorer.score(&obs).unwrap();
    // Coloured on the model's measured range, read from its model.toml.
    let scale = gamap::perception::score_scale(&config.perception).unwrap();
    assert!(
        scale.lo < 0.0 && scale.hi < 1.0,
        "sim-clip-2's range: {scale:?}"
    );
    (0..out.image.channels)
        .map(|c| heat_picture(&out.image, c, &scale).rgb)
        .collect()
}

fn differing_pixels(a: &[u8], b: &[u8]) -> usize {
    a.chunks(3).zip(b.chunks(3)).filter(|(x, y)| x != y).count()
}

#[test]
fn editing_an_attribute_changes_its_heat_map_and_no_other() {
    let config = Config::default();
    let mut h = harness(config.clone());
    wait_preview(&mut h);
    let before = heat_maps(&h);
    assert_eq!(
        before,
        direct_heat_maps(
            &config,
            &["sitting"],
            &["chair backrest", "chair seat", "chair leg"]
        ),
        "the start view's maps are the direct scoring of the simulator's frame"
    );
    h.get_by_label_contains("re-scored in");
    h.get_by_label_contains("sitting (max");

    h.get_by_label("Compare").click();
    h.run_ok();
    retype(&mut h, "geometric 2", "screen");
    wait_preview(&mut h);
    let after = heat_maps(&h);
    assert_eq!(after.len(), 4);
    // Channel 2 (geometric 2) changed; the other three are the same pixels.
    let changed = differing_pixels(&before[2], &after[2]);
    assert!(
        changed > after[2].len() / 3 / 20,
        "only {changed} pixels changed"
    );
    for c in [0, 1, 3] {
        assert_eq!(before[c], after[c], "channel {c} changed");
    }
    assert_eq!(
        after,
        direct_heat_maps(
            &config,
            &["sitting"],
            &["chair backrest", "screen", "chair leg"]
        )
    );
    // Compare: the pinned maps (before the edit) are shown beside the new ones.
    let pinned = h.state().preview.pinned.as_ref().expect("pinned");
    assert_eq!(pinned.channels[2], "chair seat");
    assert_eq!(pinned.scorers[0].heat[2].rgb, before[2]);
    h.get_by_label_contains("patch before (pinned");
    h.get_by_label_contains("screen (max");
    h.get_by_label_contains("chair seat (max");
    h.get_by_label("Clear compare").click();
    h.run_ok();
    assert!(h.state().preview.pinned.is_none());

    // L and the level aggregation re-score too (the pyramid shows L levels).
    h.get_by_label("L = 2").click();
    wait_preview(&mut h);
    let view = h.state().preview.view.as_ref().unwrap();
    assert_eq!(view.scoring.perception.levels, 2);
    assert_eq!(view.scorers[0].pyramid.as_ref().unwrap().len(), 2);
    h.get_by_label_contains("level 2 (4 patches)");
    // Scorer "both": patch and gradient side by side.
    h.get_by_label("both").click();
    wait_preview(&mut h);
    let names: Vec<_> = h
        .state()
        .preview
        .view
        .as_ref()
        .unwrap()
        .scorers
        .iter()
        .map(|s| s.scorer.clone())
        .collect();
    assert_eq!(names, ["patch", "gradient"]);
    // The scorer's radio button and the gradient maps' heading.
    assert_eq!(h.query_all_by_label("gradient").count(), 2);
}

#[test]
fn a_stale_answer_never_replaces_the_maps_of_a_newer_edit() {
    let mut h = harness(Config::default());
    wait_preview(&mut h);
    let discarded = h.state().preview.discarded;
    // Two quick edits: the first is being scored when the second is made.
    let state = h.state_mut();
    state.edit_set(|s| s.affordances[0] = "sleeping".into());
    state.update_preview();
    let first = state.preview.requested_generation().unwrap();
    state.preview.wait_taken(first);
    state.edit_set(|s| s.affordances[0] = "watching".into());
    state.update_preview();
    let second = state.preview.requested_generation().unwrap();
    assert!(second > first);
    // The first answer comes, and is dropped: the maps stay those shown before it.
    let shown_before = state.preview.view.as_ref().unwrap().generation;
    assert_eq!(state.preview.wait_one(), Some(false));
    assert_eq!(state.preview.discarded, discarded + 1);
    let view = state.preview.view.as_ref().unwrap();
    assert_eq!(view.generation, shown_before);
    assert_eq!(view.channels[0], "sitting");
    // The second answer is shown.
    wait_preview(&mut h);
    let view = h.state().preview.view.as_ref().unwrap();
    assert_eq!(
        (view.generation, view.channels[0].as_str()),
        (second, "watching")
    );
    h.get_by_label_contains("watching (max");
    assert!(h.query_by_label_contains("sleeping (max").is_none());
}

#[test]
fn the_step_slider_shows_the_frame_of_that_step_and_run_from_here_reruns_it() {
    let mut config = Config::default();
    config.perception.backend = PerceptionBackend::Oracle;
    config.detector.kind = DetectorKind::Oracle;
    let mut h = harness(config.clone());
    h.get_by_label("Run").click();
    h.run_ok();
    h.state_mut().wait_idle();
    h.run_ok();
    let row = h.state().runs.rows[0].clone();
    let record = row.record.clone().expect("the run finished");
    assert_eq!(
        row.steps.len(),
        record.metrics.steps,
        "one snapshot per step"
    );

    h.get_by_label("show this step").click();
    h.run_ok();
    for _ in 0..5 {
        h.get_by_label("next step").click();
        h.run_ok();
    }
    h.get_by_label("previous step").click();
    h.run_ok();
    assert_eq!(
        h.state().preview.choice,
        Some(FrameChoice::Step {
            run_id: row.id,
            step: 4
        })
    );
    wait_preview(&mut h);
    let view = h.state().preview.view.clone().unwrap();
    assert!(view.label.starts_with("1000-0 step 4 ("), "{}", view.label);
    h.get_by_label_contains("GA map as of this step");
    let map = view.ga_map.as_ref().expect("the GA map of that step");
    assert!(map.width > 10 && map.height > 10);

    // The same frame straight from the simulator: replay the run's first four actions.
    let set = load_split("val-mini").unwrap();
    let episode = set.episode(EPISODE).unwrap();
    let mut sim = Simulator::for_scene(&episode.scene_id, config.sim.clone()).unwrap();
    let mut obs = sim.reset(&set, episode).unwrap();
    for s in &row.steps[..4] {
        obs = sim.step(s.action).unwrap();
    }
    assert_eq!(obs.pose, row.steps[4].pose);
    assert_eq!(
        (view.frame.width, view.frame.height),
        (config.sim.width as usize, config.sim.height as usize)
    );
    assert!(
        view.frame.rgb == obs.rgb,
        "the previewed frame is not the step's render"
    );

    // Run from here: the episode again, with the edited config.
    retype(&mut h, "affordance 1", "resting");
    h.get_by_label("Run from here").click();
    h.run_ok();
    h.state_mut().wait_idle();
    h.run_ok();
    let runs = &h.state().runs.rows;
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[1].episode_id, EPISODE);
    assert_eq!(runs[1].config_hash, h.state().effective_config().hash());
    assert_eq!(runs[1].channels[0], "resting");
}

#[test]
fn an_image_file_is_scored_and_a_bad_one_is_one_sentence() {
    let dir = std::env::temp_dir().join(format!("gamap-ui-preview-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A 1280×480 picture: scaled to 640×240 first.
    let path = dir.join("wide.png");
    image::RgbImage::from_fn(1280, 480, |x, y| {
        image::Rgb([(x % 256) as u8, (y % 256) as u8, 90])
    })
    .save(&path)
    .unwrap();
    let mut h = harness(Config::default());
    wait_preview(&mut h);
    retype(&mut h, "image file", path.to_str().unwrap());
    h.get_by_label("Preview image").click();
    wait_preview(&mut h);
    let view = h.state().preview.view.as_ref().unwrap();
    assert_eq!((view.frame.width, view.frame.height), (640, 240));
    assert_eq!(view.scorers[0].heat[0].width, 320);
    assert!(view.label.contains("scaled to 640×240"), "{}", view.label);
    assert!(view.ga_map.is_none());
    // No episode behind an image: Run from here says so.
    h.get_by_label("Run from here").click();
    h.run_ok();
    assert!(
        h.state().message.contains("belongs to no episode"),
        "{}",
        h.state().message
    );

    let missing = dir.join("missing.png");
    retype(&mut h, "image file", missing.to_str().unwrap());
    h.get_by_label("Preview image").click();
    h.run_ok();
    h.state_mut().wait_preview();
    h.run_ok();
    let error = h.state().preview.error.clone().expect("an error");
    assert!(
        error.starts_with("cannot read ") && error.contains("give a PNG or JPEG file"),
        "{error}"
    );
    h.get_by_label_contains("preview: cannot read");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_failed_eval_episode_opens_replayed_and_paused_at_its_decisive_step() {
    use gamap::eval::runner::run_episode;
    use gamap::ui::PanelOptions;
    // An eval that fails episode 1004-0: 20 steps are too few to reach its goal.
    let mut config = Config::default();
    config.perception.backend = PerceptionBackend::Oracle;
    config.detector.kind = DetectorKind::Oracle;
    config.sim.max_steps = 20;
    let set = load_split("val-mini").unwrap();
    let id = "1004-0";
    let run = run_episode(&config, &set, set.episode(id).unwrap(), None).unwrap();
    assert!(!run.record.metrics.success);
    let first = *run
        .record
        .decisive
        .first()
        .expect("a failure names its decisive steps");
    let dir = std::env::temp_dir().join(format!("gamap-ui-decisive-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("config.toml"), config.to_toml()).unwrap();
    std::fs::write(
        dir.join("episodes.jsonl"),
        format!("{}\n", serde_json::to_string(&run.record).unwrap()),
    )
    .unwrap();

    let state = PanelState::new(
        PanelOptions {
            config: Config::default(),
            split: "val-mini".into(),
            dataset: None,
            scenes: Default::default(),
            eval_dir: Some(dir.clone()),
            episode: Some(id.into()),
            record: RecordTo::Off,
            open_at_decisive: true,
        },
        std::sync::Arc::new(|| {}),
    )
    .expect("the panel starts");
    let mut h = Harness::builder()
        .with_size([1600.0, 2400.0])
        .build_ui_state(|ui, s: &mut PanelState| s.ui(ui), state);
    // The replay pauses at the decisive step, with the window drawing all the while (the
    // preview must keep the step chosen while the run has not reached it).
    let started = std::time::Instant::now();
    loop {
        h.run_ok();
        let at = h.state().runs.live.as_ref().map(|s| s.step);
        assert!(
            at.is_none_or(|s| s <= first.step),
            "it went past step {}",
            first.step
        );
        if h.state().runs.paused() && at == Some(first.step) {
            break;
        }
        assert!(started.elapsed().as_secs() < 120, "the replay never paused");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert_eq!(
        h.state().preview.choice,
        Some(FrameChoice::Step {
            run_id: h.state().runs.rows[0].id,
            step: first.step
        })
    );
    assert!(h.state().runs.paused());
    let replay = h.state().runs.rows[0].clone();
    assert_eq!(replay.side, gamap::ui::state::Side::Replay);
    assert_eq!(replay.config_hash, config.hash());
    wait_preview(&mut h);
    let view = h.state().preview.view.clone().unwrap();
    assert!(
        view.label
            .starts_with(&format!("{id} step {} (", first.step)),
        "{}",
        view.label
    );
    h.get_by_label_contains(&format!(
        "decisive: step {}: {}",
        first.step,
        first.kind.describe()
    ));
    h.get_by_label("Open at decisive step");
    // Resumed, it ends as the eval's run did.
    h.get_by_label("Resume").click();
    h.run_ok();
    h.state_mut().wait_idle();
    let record = h.state().runs.rows[0]
        .record
        .clone()
        .expect("the replay finished");
    assert!(
        record.same_result(&run.record),
        "{record:?}\n{:?}",
        run.record
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_answer_for_the_frame_left_is_dropped_while_the_next_one_waits_for_its_step() {
    let mut config = Config::default();
    config.detector.kind = DetectorKind::Oracle;
    let mut h = harness(config);
    wait_preview(&mut h);
    let state = h.state_mut();
    let shown = state.preview.view.as_ref().unwrap().generation;
    // An edit re-scores the start view; the thread takes it ...
    state.edit_set(|s| s.affordances[0] = "resting".into());
    state.update_preview();
    let pending = state.preview.requested_generation().unwrap();
    state.preview.wait_taken(pending);
    // ... and meanwhile the user picks step 5 of a run that is paused at step 0.
    state.step().unwrap();
    let at = state.wait_step().expect("a first step");
    assert_eq!(at.step, 0);
    state.preview_step(at.run_id, 5);
    state.update_preview();
    assert_eq!(
        state.preview.waiting.as_deref(),
        Some(format!("waiting for run {} to reach step 5", at.run_id).as_str())
    );
    // The start view's answer comes: it is not the frame shown now, so it is dropped.
    assert_eq!(state.preview.wait_one(), Some(false));
    assert_eq!(state.preview.view.as_ref().unwrap().generation, shown);
    state.runs.cancel();
    state.wait_idle();
}

#[test]
fn a_multi_storey_run_shows_each_storeys_ga_map_with_a_storey_selector() {
    use gamap::config::{Method, StoreyMode};
    // s20001-2: nearest-frontier with oracle perception climbs to the bed a storey up.
    let mut config = Config::privileged_oracle();
    config.policy.method = Method::NearestFrontier;
    config.agent.storeys = StoreyMode::Multi;
    let state = gamap::ui::PanelState::new(
        gamap::ui::PanelOptions {
            config,
            split: "hm3d-like-val-mini".into(),
            dataset: None,
            scenes: Default::default(),
            eval_dir: None,
            episode: Some("s20001-2".into()),
            record: RecordTo::Off,
            open_at_decisive: false,
        },
        std::sync::Arc::new(|| {}),
    )
    .expect("the panel starts");
    let mut h = Harness::builder()
        .with_size([1600.0, 2400.0])
        .build_ui_state(|ui, s: &mut gamap::ui::PanelState| s.ui(ui), state);
    h.run_ok();
    h.get_by_label("Run").click();
    h.run_ok();
    h.state_mut().wait_idle();
    h.run_ok();
    let row = h.state().runs.rows[0].clone();
    assert!(row.record.as_ref().expect("finished").metrics.success);
    let up = row
        .steps
        .iter()
        .position(|s| s.storey == 1)
        .expect("the agent reached storey 1");
    // The step after arriving: the agent's storey is 1, storey 0 kept as it was left.
    let last_below = &row.steps[up - 1];
    let here = &row.steps[up + 1];
    assert_eq!(last_below.storey, 0);
    assert_eq!(
        here.other_storeys
            .iter()
            .map(|(k, _)| *k)
            .collect::<Vec<_>>(),
        vec![0]
    );
    assert!(here.other_storeys[0].1 == last_below.ga_map_png);
    h.state_mut().preview_step(row.id, up + 1);
    wait_preview(&mut h);
    let view = h.state().preview.view.clone().unwrap();
    assert_eq!((view.storey, view.storeys()), (1, vec![0, 1]));
    h.get_by_label_contains("GA map as of this step");
    // Storey 0 picked: its map as the agent left it, decoded from the last step down there.
    h.get_by_label("0").click();
    h.run_ok();
    h.get_by_label_contains("GA map of storey 0 as the agent last left it");
    let shown = view.storey_map(0).expect("storey 0's map");
    let left = image::load_from_memory(&last_below.ga_map_png)
        .unwrap()
        .to_rgb8();
    assert_eq!(
        (shown.width, shown.height),
        (left.width() as usize, left.height() as usize)
    );
    assert!(shown.rgb == left.into_raw());
    // Back to the agent's storey.
    h.get_by_label("1 (the agent's)").click();
    h.run_ok();
    h.get_by_label_contains("GA map as of this step");
    assert_eq!(h.state().preview.storey_shown, None);
}
