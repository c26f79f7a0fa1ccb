//! The shipped simulator-trained model (`models/sim-clip-2`), loaded through the normal model
//! directory, tells a chair's backrest from a screen and leaves on renders of evaluation houses
//! it was never trained on (training used houses 0–399; these are `val` houses 1000+).

use std::path::Path;
use std::sync::Arc;

use gamap::perception::LevelAggregation;
use gamap::perception::PatchScorer;
use gamap::perception::clip::{ClipModel, resolve_model_dir};
use gamap::sim::dataset::{DatasetSpec, cut_patches, make_view};
use gamap::sim::house::generate_house;
use gamap::sim::nav::NavGrid;
use gamap::sim::render::{Frame, PrimitiveRenderer};

/// Share of a patch's model input that must show a chair's backrest for it to count.
const MIN_BACKREST: f64 = 0.25;

#[test]
fn most_chair_backrest_patches_score_backrest_above_screen_and_leaves() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/sim-clip-2");
    let dir = resolve_model_dir(dir.to_str().unwrap()).expect("the shipped model directory");
    let model = Arc::new(
        ClipModel::load(&dir, 2, gamap::perception::Precision::Fp32)
            .expect("the shipped model loads (ONNX Runtime from .venv)"),
    );
    let levels = 3;
    let mut scorer = PatchScorer::new(model, levels, LevelAggregation::Average);
    let attributes = gamap::attributes::AttributeSet {
        target: "chair".into(),
        affordances: vec![],
        geometric: vec!["backrest".into(), "screen".into(), "leaves".into()],
        provenance: gamap::attributes::Provenance::Edited,
    };
    gamap::perception::Scorer::set_attributes(&mut scorer, &attributes).unwrap();

    let mut spec = DatasetSpec::new((1000..1012).collect(), 8, levels, 64, 11);
    spec.aimed_fraction = 1.0;
    let (mut checked, mut wrong) = (0usize, Vec::new());
    for &seed in &spec.houses {
        let house = generate_house(seed);
        let renderer = PrimitiveRenderer::new(&house.scene);
        let nav = NavGrid::build(&house.scene, spec.camera.nav);
        let mut frame = Frame::new(spec.camera.width, spec.camera.height);
        for view in 0..spec.views_per_house {
            make_view(&spec, &house, &renderer, &nav, view, &mut frame);
            let patches = cut_patches(&frame, &house, levels, spec.size);
            let (out, _) = scorer
                .score_rgb(&frame.rgb, frame.width as usize, frame.height as usize)
                .unwrap();
            let pyramid = out.pyramid.expect("the patch scorer fills the pyramid");
            for (_, record) in patches {
                let backrest = record
                    .object_parts
                    .get("chair/backrest")
                    .copied()
                    .unwrap_or(0.0);
                let other = |part: &str| record.parts.get(part).copied().unwrap_or(0.0);
                // Patches that also show a screen or leaves are ambiguous: either answer is right.
                if backrest < MIN_BACKREST || other("screen") > 0.0 || other("leaves") > 0.0 {
                    continue;
                }
                let s = &pyramid[record.level - 1][record.patch];
                checked += 1;
                if !(s[0] > s[1] && s[0] > s[2]) {
                    wrong.push((seed, view, record.level, record.patch, s.clone()));
                }
            }
        }
    }
    // The model is small and simulator-trained: its card reports ~90 % of backrest patches
    // right on these houses. Demand a clear majority, and print the misses.
    assert!(
        checked >= 15,
        "only {checked} patches show a chair backrest"
    );
    let right = checked - wrong.len();
    assert!(
        right * 10 >= checked * 8,
        "only {right} of {checked} backrest patches score backrest above screen and leaves; misses: {wrong:?}"
    );
    eprintln!("{right} of {checked} chair-backrest patches score backrest highest");
}

/// The built-in default runs the shipped model by name, with the zero-shot detector at the
/// threshold calibrated for it on the `calib` split (recorded in its `model.toml`), and the
/// categorical baseline detects by the name alone.
#[test]
fn the_default_config_detects_with_the_models_calibrated_thresholds() {
    use gamap::agent::{Detector, ZeroShotDetector};
    use gamap::attributes::AttributeSet;
    use gamap::config::{Config, DetectorKind, Method};
    use gamap::perception::clip::manifest::Manifest;
    use gamap::perception::{DetectionQuery, PerceptionBackend};
    use gamap::task::Category;

    let config = Config::default();
    assert_eq!(config.perception.backend, PerceptionBackend::Clip);
    assert_eq!(config.detector.kind, DetectorKind::ZeroShot);
    let dir = resolve_model_dir(&config.perception.model).expect("sim-clip resolves by name");
    let manifest = Manifest::load(&dir).unwrap();
    let threshold_of = |q: DetectionQuery| {
        manifest
            .detection
            .iter()
            .find(|d| {
                d.query == q
                    && d.levels == 3
                    && d.level_aggregation == config.detector.level_aggregation
                    && d.localisation == config.detector.localisation
                    && d.min_pixels == 200
                    && d.negatives == config.detector.negatives
            })
            .map(|d| d.threshold)
            .expect("a calibration per query")
    };
    let attributes = AttributeSet::curated(Category::Chair, 1, 3).unwrap();
    let d = ZeroShotDetector::from_config(&config, Category::Chair, &attributes).unwrap();
    assert_eq!(d.threshold(), threshold_of(config.detector.query));
    assert!(!d.is_privileged());
    assert!(
        d.name().contains(config.detector.query.name()),
        "{}",
        d.name()
    );

    // sim-clip cannot read the held-out name "sofa": the default query falls back to the
    // attributes alone, at their own calibrated threshold.
    let sofa_attributes = AttributeSet::curated(Category::Sofa, 1, 3).unwrap();
    let d = ZeroShotDetector::from_config(&config, Category::Sofa, &sofa_attributes).unwrap();
    assert_eq!(d.threshold(), threshold_of(DetectionQuery::Attributes));
    assert!(d.name().ends_with(", attributes)"), "{}", d.name());

    let mut cow = config.clone();
    cow.policy.method = Method::Categorical;
    let d = ZeroShotDetector::from_config(&cow, Category::Chair, &attributes).unwrap();
    assert_eq!(d.threshold(), threshold_of(DetectionQuery::Name));
    assert!(d.name().contains("name)"), "{}", d.name());

    // The whole patch has its own calibration, at another threshold.
    let mut patch = config.clone();
    patch.detector.localisation = gamap::perception::DetectionLocalisation::Patch;
    let d = ZeroShotDetector::from_config(&patch, Category::Chair, &attributes).unwrap();
    assert_ne!(d.threshold(), threshold_of(config.detector.query));

    // The level max has its own calibration (whole patch, without negatives); with the
    // default negatives it has none, and the refusal names the aggregation.
    let mut max = patch.clone();
    max.detector.level_aggregation = gamap::perception::LevelAggregation::Max;
    let err = ZeroShotDetector::from_config(&max, Category::Chair, &attributes)
        .err()
        .expect("max with negatives is not calibrated")
        .to_string();
    assert!(err.contains("3 levels (max, patch localisation)"), "{err}");
    max.detector.negatives.clear();
    let d = ZeroShotDetector::from_config(&max, Category::Chair, &attributes).unwrap();
    let max_entry = manifest
        .detection
        .iter()
        .find(|e| {
            e.query == config.detector.query
                && e.level_aggregation == gamap::perception::LevelAggregation::Max
                && e.negatives.is_empty()
        })
        .expect("a level-max calibration");
    assert_eq!(d.threshold(), max_entry.threshold);
    assert_ne!(max_entry.threshold, threshold_of(config.detector.query));

    // Settings the model was not calibrated for are refused, unless a threshold is given.
    let mut other = config.clone();
    other.detector.levels = 2;
    let err = ZeroShotDetector::from_config(&other, Category::Chair, &attributes)
        .err()
        .expect("uncalibrated settings are refused")
        .to_string();
    assert!(
        err.contains("2 levels") && err.contains("calibrate-detector"),
        "{err}"
    );
    other.detector.threshold = Some(0.5);
    let d = ZeroShotDetector::from_config(&other, Category::Chair, &attributes).unwrap();
    assert_eq!(d.threshold(), 0.5);
}

/// A detector for `target` on the default config with the listed negatives
/// (`config::DEFAULT_NEGATIVES`) and a fixed threshold (these tests are about the negatives, not
/// the calibration).
fn detector_for(
    target: gamap::task::Category,
    edit: impl FnOnce(&mut gamap::config::Config),
) -> gamap::agent::ZeroShotDetector {
    let mut config = gamap::config::Config::default();
    config.detector.threshold = Some(0.5);
    config.detector.negatives = gamap::config::DEFAULT_NEGATIVES
        .iter()
        .map(|s| s.to_string())
        .collect();
    edit(&mut config);
    let attributes = gamap::attributes::AttributeSet::curated(target, 1, 3).unwrap();
    gamap::agent::ZeroShotDetector::from_config(&config, target, &attributes).unwrap()
}

#[test]
fn the_detector_drops_negatives_that_name_the_target_or_that_the_model_cannot_read() {
    use gamap::task::Category;
    let has = |d: &gamap::agent::ZeroShotDetector, p: &str| d.negatives().iter().any(|n| n == p);
    let chair = detector_for(Category::Chair, |_| {});
    assert!(!has(&chair, "a chair"), "{:?}", chair.negatives());
    // sim-clip never saw the word "sofa": it reads "a sofa" as the empty caption.
    assert!(!has(&chair, "a sofa"), "{:?}", chair.negatives());
    for kept in ["a wall", "the floor", "a bed", "a tv", "a bathtub"] {
        assert!(
            has(&chair, kept),
            "{kept} missing from {:?}",
            chair.negatives()
        );
    }
    // "tv monitor" shares a word with "a tv".
    let tv = detector_for(Category::TvMonitor, |_| {});
    assert!(
        !has(&tv, "a tv") && has(&tv, "a chair"),
        "{:?}",
        tv.negatives()
    );
    let off = detector_for(Category::Chair, |c| c.detector.negatives.clear());
    assert!(off.negatives().is_empty());
}

#[test]
fn a_pixel_is_detected_only_where_its_finest_patch_scores_the_query_above_every_negative() {
    use gamap::attributes::{AttributeSet, Provenance};
    use gamap::config::Config;
    use gamap::geometry::patch_bounds;
    use gamap::observation::Action;
    use gamap::perception::DetectionQuery;
    use gamap::perception::Scorer;
    use gamap::sim::env::Simulator;
    use gamap::sim::episode::load_split;
    use gamap::task::Category;

    let phrases = ["backrest", "a wall", "a tv"];
    let edit = |c: &mut Config, negatives: &[&str]| {
        c.detector.query = DetectionQuery::Attributes;
        c.detector.negatives = negatives.iter().map(|s| s.to_string()).collect();
    };
    let attributes = AttributeSet {
        target: "chair".into(),
        affordances: vec![],
        geometric: vec![phrases[0].into()],
        provenance: Provenance::Edited,
    };
    let make = |negatives: &[&str]| {
        let mut config = Config::default();
        config.detector.threshold = Some(0.5);
        edit(&mut config, negatives);
        gamap::agent::ZeroShotDetector::from_config(&config, Category::Chair, &attributes).unwrap()
    };
    let mut contrastive = make(&phrases[1..]);
    let mut plain = make(&[]);
    assert_eq!(contrastive.negatives(), ["a wall", "a tv"]);

    // The reference: the same phrases through a plain patch scorer.
    let dir = resolve_model_dir("sim-clip-2").unwrap();
    let model = Arc::new(ClipModel::load(&dir, 2, gamap::perception::Precision::Fp32).unwrap());
    let mut reference = PatchScorer::new(model, 3, LevelAggregation::Average);
    reference
        .set_attributes(&AttributeSet {
            geometric: phrases.iter().map(|s| s.to_string()).collect(),
            ..attributes.clone()
        })
        .unwrap();

    // A chair 1.8 m from the start, and a full turn: walls win most patches, the chair some.
    let set = load_split("val").unwrap();
    let episode = set.episode("1000-0").unwrap();
    let mut sim = Simulator::for_scene(&episode.scene_id, Config::default().sim).unwrap();
    let mut o = sim.reset(&set, episode).unwrap();
    let (mut beaten, mut kept) = (0, 0);
    for _ in 0..12 {
        let with = contrastive.score_frame(&o, None).unwrap();
        let without = plain.score_frame(&o, None).unwrap();
        let out = reference.score(&o).unwrap();
        let finest = out.pyramid.as_ref().unwrap().last().unwrap();
        let (w, h) = (o.intrinsics.width as usize, o.intrinsics.height as usize);
        for (p, s) in finest.iter().enumerate() {
            let is_beaten = s[1] >= s[0] || s[2] >= s[0];
            let (r0, r1, c0, c1) = patch_bounds(w, h, 4, p / 4, p % 4);
            for r in r0..r1 {
                for c in c0..c1 {
                    let i = r * w + c;
                    // Without negatives the score is the query's own pyramid average.
                    assert!((without[i] - out.image.channel(0)[i]).abs() < 1e-5);
                    if is_beaten {
                        assert_eq!(with[i], f32::NEG_INFINITY, "patch {p} pixel {i}");
                    } else {
                        assert_eq!(with[i], without[i], "patch {p} pixel {i}");
                    }
                }
            }
            if is_beaten {
                beaten += 1;
            } else {
                kept += 1;
            }
        }
        o = sim.step(Action::TurnLeft).unwrap();
    }
    // Both cases occurred, so the test checked both.
    assert!(beaten > 0 && kept > 0, "beaten {beaten}, kept {kept}");
}

#[test]
fn candidate_pixels_pass_the_lower_threshold_and_strong_ones_the_confirmation_threshold() {
    use gamap::agent::Detector;
    use gamap::config::Config;
    use gamap::observation::Action;
    use gamap::sim::env::Simulator;
    use gamap::sim::episode::load_split;
    use gamap::task::Category;

    // A chair 1.8 m from the start, seen over a full turn.
    let set = load_split("val").unwrap();
    let episode = set.episode("1000-0").unwrap();
    let min_pixels = Config::default().detector.min_pixels;
    // Thresholds between the frames' own scores, so that both kinds of detection occur: each
    // frame's `min_pixels`-th best in-band score (what a threshold must not exceed for the
    // frame to detect), the best frame's as the confirmation threshold and the median frame's
    // as the candidate one. The scores do not depend on the thresholds.
    // Without negatives (they are another test's subject): plain query scores.
    let mut probe = detector_for(Category::Chair, |c| c.detector.negatives.clear());
    let mut sim = Simulator::for_scene(&episode.scene_id, Config::default().sim).unwrap();
    let mut o = sim.reset(&set, episode).unwrap();
    let mut reach = Vec::new();
    for _ in 0..12 {
        let scores = probe.score_frame(&o, None).unwrap();
        let mut in_band: Vec<f32> = (0..scores.len())
            .filter(|&i| probe.band().contains(&o, i) && scores[i].is_finite())
            .map(|i| scores[i])
            .collect();
        in_band.sort_by(|a, b| b.total_cmp(a));
        if let Some(&s) = in_band.get(min_pixels - 1) {
            reach.push(s);
        }
        o = sim.step(Action::TurnLeft).unwrap();
    }
    reach.sort_by(|a, b| b.total_cmp(a));
    let (strong, candidate) = (reach[0], reach[reach.len() / 2]);
    assert!(candidate < strong, "the frames' scores differ: {reach:?}");
    let mut detector = detector_for(Category::Chair, |c| {
        c.detector.negatives.clear();
        c.detector.threshold = Some(strong);
        c.detector.candidate_threshold = Some(candidate);
    });
    assert_eq!(detector.candidate_threshold(), candidate);
    let mut sim = Simulator::for_scene(&episode.scene_id, Config::default().sim).unwrap();
    let mut o = sim.reset(&set, episode).unwrap();
    let (mut candidates_only, mut both) = (0, 0);
    for _ in 0..12 {
        let scores = detector.score_frame(&o, None).unwrap();
        let band = detector.band();
        let want = |t: f32| -> Vec<u32> {
            (0..scores.len())
                .filter(|&i| scores[i] >= t && band.contains(&o, i))
                .map(|i| i as u32)
                .collect()
        };
        let (want_all, want_strong) = (want(candidate), want(strong));
        match detector.detect(&o, None).unwrap() {
            None => assert!(want_all.len() < min_pixels),
            Some(d) => {
                assert_eq!(d.pixels, want_all);
                if want_strong.len() >= min_pixels {
                    assert_eq!(d.strong_pixels, want_strong);
                    both += 1;
                } else {
                    assert!(d.strong_pixels.is_empty());
                    candidates_only += 1;
                }
            }
        }
        o = sim.step(Action::TurnLeft).unwrap();
    }
    assert!(
        both > 0 && candidates_only > 0,
        "strong {both}, candidate-only {candidates_only}: pick thresholds that show both"
    );
}

#[test]
fn grad_cam_localisation_keeps_the_part_of_a_detected_patch_that_shows_the_target() {
    use gamap::config::Config;
    use gamap::observation::Action;
    use gamap::perception::DetectionLocalisation;
    use gamap::sim::env::Simulator;
    use gamap::sim::episode::load_split;
    use gamap::task::Category;

    // The same detector twice, the whole patch against Grad-CAM inside it; a fixed threshold
    // (this test is about where the pixels go, not the calibration).
    let make = |localisation| {
        detector_for(Category::Chair, |c| {
            c.detector.localisation = localisation;
            c.detector.threshold = Some(0.4);
            // Without negatives (another test's subject), so that whole patches fire.
            c.detector.negatives.clear();
        })
    };
    let mut patch = make(DetectionLocalisation::Patch);
    let mut cam = make(DetectionLocalisation::GradCam);
    let floor = cam.candidate_threshold();

    // A chair 1.8 m from the start, and a full turn.
    let set = load_split("val").unwrap();
    let episode = set.episode("1000-0").unwrap();
    let goal_ids: Vec<u16> = set
        .goals(episode)
        .iter()
        .map(|g| g.object_id as u16)
        .collect();
    let mut sim = Simulator::for_scene(&episode.scene_id, Config::default().sim).unwrap();
    let mut o = sim.reset(&set, episode).unwrap();
    // Detected pixels (at or above the threshold), and those of them on the chair.
    let (mut patch_hits, mut patch_all, mut cam_hits, mut cam_all) = (0usize, 0usize, 0, 0);
    let mut reweighed = 0;
    for _ in 0..12 {
        let whole = patch.score_frame(&o, None).unwrap();
        let refined = cam.score_frame(&o, None).unwrap();
        let mask = sim.privileged().instance_mask().to_vec();
        for (i, (&w, &r)) in whole.iter().zip(&refined).enumerate() {
            // The invariant: a patch reaching the candidate threshold keeps its score times a
            // weight in [0, 1]; everything else is untouched.
            if w.is_finite() && w > 0.0 && w >= floor {
                assert!(r <= w + 1e-6 && r >= 0.0, "pixel {i}: {r} from {w}");
                if r < w {
                    reweighed += 1;
                }
            } else {
                // (Scores are constant over a finest patch: its pixels share all their patches.)
                assert_eq!(r, w, "pixel {i}");
            }
            let on_chair = goal_ids.contains(&mask[i]);
            if w >= patch.threshold() {
                patch_all += 1;
                patch_hits += on_chair as usize;
            }
            if r >= cam.threshold() {
                cam_all += 1;
                cam_hits += on_chair as usize;
            }
        }
        o = sim.step(Action::TurnLeft).unwrap();
    }
    assert!(
        reweighed > 0 && patch_all > 0 && cam_all > 0,
        "reweighed {reweighed}, patch {patch_hits}/{patch_all}, grad-cam {cam_hits}/{cam_all}"
    );
    let share = |hits: usize, all: usize| hits as f64 / all as f64;
    // Grad-CAM keeps fewer pixels, and a larger share of them show the chair.
    assert!(cam_all < patch_all, "{cam_all} vs {patch_all}");
    assert!(
        share(cam_hits, cam_all) > share(patch_hits, patch_all),
        "on the chair: grad-cam {cam_hits}/{cam_all}, patch {patch_hits}/{patch_all}"
    );
}

#[test]
fn pixel_channels_keep_the_leading_images_and_the_whole_pyramid() {
    use gamap::perception::Scorer;
    use gamap::sim::env::Simulator;
    use gamap::sim::episode::load_split;

    let dir = resolve_model_dir("sim-clip-2").unwrap();
    let model = Arc::new(ClipModel::load(&dir, 2, gamap::perception::Precision::Fp32).unwrap());
    let attributes = gamap::attributes::AttributeSet {
        target: "chair".into(),
        affordances: vec!["sitting".into()],
        geometric: vec!["backrest".into(), "a wall".into(), "a tv".into()],
        provenance: gamap::attributes::Provenance::Edited,
    };
    let mut all = PatchScorer::new(model.clone(), 3, LevelAggregation::Average);
    all.set_attributes(&attributes).unwrap();
    let mut two = PatchScorer::new(model, 3, LevelAggregation::Average);
    two.set_attributes(&attributes).unwrap();
    two.set_pixel_channels(2);

    let set = load_split("val").unwrap();
    let episode = set.episode("1000-0").unwrap();
    let mut sim =
        Simulator::for_scene(&episode.scene_id, gamap::config::Config::default().sim).unwrap();
    let o = sim.reset(&set, episode).unwrap();
    let full = all.score(&o).unwrap();
    let part = two.score(&o).unwrap();
    assert_eq!(full.image.channels, 4);
    assert_eq!(part.image.channels, 2);
    let n = full.image.width * full.image.height;
    assert_eq!(part.image.data.len(), 2 * n);
    // The two leading images are the same numbers; the pyramid holds all four channels.
    assert_eq!(part.image.data[..], full.image.data[..2 * n]);
    assert_eq!(part.pyramid, full.pyramid);
    let finest = part.pyramid.as_ref().unwrap().last().unwrap();
    assert!(finest.iter().all(|patch| patch.len() == 4));
    // More pixel channels than there are channels means all of them.
    two.set_pixel_channels(9);
    assert_eq!(two.score(&o).unwrap().image, full.image);
}
