//! The shipped simulator-trained model (`models/sim-clip`), loaded through the normal model
//! directory, tells a chair's backrest from a screen and leaves on renders of evaluation houses
//! it was never trained on (training used houses 0–399; these are `val` houses 1000+).

use std::path::Path;
use std::sync::Arc;

use gamap::config::LevelAggregation;
use gamap::perception::PatchScorer;
use gamap::perception::clip::{ClipModel, resolve_model_dir};
use gamap::sim::dataset::{DatasetSpec, cut_patches, make_view};
use gamap::sim::house::generate_house;
use gamap::sim::nav::NavGrid;
use gamap::sim::render::{Frame, Renderer};

/// Share of a patch's model input that must show a chair's backrest for it to count.
const MIN_BACKREST: f64 = 0.25;

#[test]
fn most_chair_backrest_patches_score_backrest_above_screen_and_leaves() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/sim-clip");
    let dir = resolve_model_dir(dir.to_str().unwrap()).expect("the shipped model directory");
    let model = Arc::new(
        ClipModel::load(&dir, 2, gamap::config::Precision::Fp32)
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
        let renderer = Renderer::new(&house.scene);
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
    use gamap::config::{Config, DetectionQuery, DetectorKind, Method, PerceptionBackend};
    use gamap::perception::clip::manifest::Manifest;
    use gamap::sim::scene::Category;

    let config = Config::default();
    assert_eq!(config.perception.backend, PerceptionBackend::Clip);
    assert_eq!(config.detector.kind, DetectorKind::ZeroShot);
    let dir = resolve_model_dir(&config.perception.model).expect("sim-clip resolves by name");
    let manifest = Manifest::load(&dir).unwrap();
    let threshold_of = |q: DetectionQuery| {
        manifest
            .detection
            .iter()
            .find(|d| d.query == q && d.levels == 3 && d.min_pixels == 200)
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

    let mut cow = config.clone();
    cow.policy.method = Method::Categorical;
    let d = ZeroShotDetector::from_config(&cow, Category::Chair, &attributes).unwrap();
    assert_eq!(d.threshold(), threshold_of(DetectionQuery::Name));
    assert!(d.name().contains("name)"), "{}", d.name());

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
