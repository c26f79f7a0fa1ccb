//! CLIP on ONNX Runtime against the PyTorch references in `tests/fixtures/clip-parity`
//! (see its README): tokenizer ids, Pillow-exact preprocessing, embeddings, cosines, Grad-CAM,
//! the scorers on a real frame, and the error sentences. Needs ONNX Runtime: `.ci/run` makes
//! the project's `.venv` with `onnxruntime==1.32.0`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use gamap::attributes::{AttributeSet, Provenance};
use gamap::geometry::{Intrinsics, Pose2};
use gamap::observation::Observation;
use gamap::perception::clip::{ClipModel, ClipTokenizer};
use gamap::perception::preprocess::RgbRegion;
use gamap::perception::{CategoricalScorer, GradientScorer, PatchScorer, Scorer};
use gamap::perception::{LevelAggregation, Precision};
use serde_json::Value;
use sha2::{Digest, Sha256};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn tiny_dir() -> PathBuf {
    fixtures().join("clip-tiny")
}

fn parity(rel: &str) -> PathBuf {
    fixtures().join("clip-parity").join(rel)
}

fn reference() -> Value {
    let text = std::fs::read_to_string(parity("reference.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn floats(v: &Value) -> Vec<f32> {
    match v {
        Value::Array(a) => a.iter().flat_map(floats).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap() as f32],
        other => panic!("not a number array: {other}"),
    }
}

fn load_rgb(path: &Path) -> (Vec<u8>, usize, usize) {
    // Grey and RGBA fixtures become RGB the way PIL's convert("RGB") does: level copied, alpha
    // dropped.
    let img = image::open(path).unwrap().to_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    (img.into_raw(), w, h)
}

fn model() -> Arc<ClipModel> {
    ClipModel::shared(&tiny_dir(), 2, Precision::Fp32).unwrap()
}

fn phrases(r: &Value) -> Vec<String> {
    r["phrases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap().to_string())
        .collect()
}

fn attribute_set(phrases: &[String]) -> AttributeSet {
    AttributeSet {
        target: "chair".into(),
        affordances: Vec::new(),
        geometric: phrases.to_vec(),
        provenance: Provenance::Edited,
    }
}

fn observation(rgb: Vec<u8>, w: usize, h: usize) -> Observation {
    Observation {
        step: 0,
        rgb,
        depth: vec![1.0; w * h],
        depth_clip: None,
        intrinsics: Intrinsics::from_hfov(w as u32, h as u32, 79f64.to_radians()),
        pose: Pose2::new(0.0, 0.0, 0.0),
        world_from_camera: nalgebra::Isometry3::identity(),
    }
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[test]
fn tokenizer_ids_equal_open_clip() {
    let text = std::fs::read_to_string(parity("tokens.json")).unwrap();
    let tokens: Value = serde_json::from_str(&text).unwrap();
    let tok = ClipTokenizer::load(&tiny_dir().join("tokenizer.json"), 77).unwrap();
    let list = tokens["phrases"].as_array().unwrap();
    assert!(list.len() >= 27);
    let mut truncated = 0;
    for p in list {
        let expected: Vec<u32> = p["ids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| i.as_u64().unwrap() as u32)
            .collect();
        let got = tok.encode(p["text"].as_str().unwrap()).unwrap();
        assert_eq!(got, expected, "phrase {:?}", p["text"]);
        if p["truncated"].as_bool().unwrap() {
            truncated += 1;
            assert_eq!(got[76], 49407, "a cut sequence ends with the end token");
        }
    }
    assert_eq!(truncated, 2, "the fixture has two over-long phrases");
}

#[test]
fn preprocessing_is_bit_exact_on_every_fixture_image() {
    let r = reference();
    let stats = |k: &str| -> [f32; 3] { floats(&r["preprocessing"][k]).try_into().unwrap() };
    let pre =
        gamap::perception::preprocess::ClipPreprocessor::new(224, stats("mean"), stats("std"));
    let images = r["images"].as_object().unwrap();
    assert_eq!(images.len(), 6);
    for (name, info) in images {
        let (rgb, w, h) = load_rgb(&parity(info["file"].as_str().unwrap()));
        let region = RgbRegion::full(&rgb, w, h).unwrap();
        let g = pre.geometry(w, h);
        let resized: Vec<u64> = info["resized"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        let offset: Vec<u64> = info["crop_offset"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        assert_eq!(
            (
                g.resized_width as u64,
                g.resized_height as u64,
                g.left as u64,
                g.top as u64
            ),
            (resized[0], resized[1], offset[0], offset[1]),
            "{name}"
        );
        let ours = pre.resize_crop(&region).unwrap();
        let (theirs, tw, th) = load_rgb(&parity(info["preprocessed"].as_str().unwrap()));
        assert_eq!((tw, th), (224, 224));
        let differing = ours.iter().zip(&theirs).filter(|(a, b)| a != b).count();
        assert_eq!(differing, 0, "{name}: {differing} bytes differ from Pillow");
        assert_eq!(
            sha256_hex(&ours),
            info["preprocessed_rgb_sha256"].as_str().unwrap()
        );
    }
    // Every pyramid patch of both pyramid images, by hash; the saved ones byte by byte.
    let mut checked = 0;
    for (name, pyr) in r["pyramid"]["images"].as_object().unwrap() {
        let (rgb, w, h) = load_rgb(&parity(&format!("images/{name}.png")));
        let frame = RgbRegion::full(&rgb, w, h).unwrap();
        for p in pyr["patches"].as_array().unwrap() {
            let b: Vec<usize> = p["box"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap() as usize)
                .collect();
            let patch = frame.crop(b[0], b[1], b[2] - b[0], b[3] - b[1]).unwrap();
            let ours = pre.resize_crop(&patch).unwrap();
            assert_eq!(
                sha256_hex(&ours),
                p["preprocessed_rgb_sha256"].as_str().unwrap(),
                "{name} patch {p}"
            );
            if let Some(file) = p["preprocessed"].as_str() {
                assert_eq!(ours, load_rgb(&parity(file)).0, "{file}");
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 42);
}

#[test]
fn embeddings_and_cosines_match_pytorch() {
    let r = reference();
    let m = model();
    let phrases = phrases(&r);
    let refs: Vec<&str> = phrases.iter().map(String::as_str).collect();
    let text = m.encode_phrases(&refs).unwrap();
    let expected_text = floats(&r["text_embeds"]);
    let d = text_diff(&text, &expected_text);
    assert!(d < 1e-5, "text embeddings differ by {d}");

    let pre = m.preprocessor();
    for (name, info) in r["images"].as_object().unwrap() {
        let (rgb, w, h) = load_rgb(&parity(info["file"].as_str().unwrap()));
        let mut pixels = vec![0f32; 3 * 224 * 224];
        pre.preprocess_into(&RgbRegion::full(&rgb, w, h).unwrap(), &mut pixels)
            .unwrap();
        let emb = m.encode_pixels(&pixels, 1).unwrap();
        let d = max_abs_diff(&emb, &floats(&info["image_embed"]));
        assert!(d < 1e-5, "{name}: image embedding differs by {d}");
    }
}

fn text_diff(a: &[f32], b: &[f32]) -> f32 {
    max_abs_diff(a, b)
}

#[test]
fn patch_scorer_reproduces_the_reference_pyramid_and_its_per_pixel_averages() {
    let r = reference();
    let phrases = phrases(&r);
    let c = phrases.len();
    for name in ["render_640x480", "synthetic_500x375"] {
        let pyr = &r["pyramid"]["images"][name];
        let (rgb, w, h) = load_rgb(&parity(&format!("images/{name}.png")));
        let mut scorer = PatchScorer::new(model(), 3, LevelAggregation::Average);
        scorer.set_attributes(&attribute_set(&phrases)).unwrap();
        let out = scorer.score(&observation(rgb, w, h)).unwrap();
        let levels = out.pyramid.as_ref().unwrap();
        assert_eq!(
            levels.iter().map(Vec::len).collect::<Vec<_>>(),
            vec![1, 4, 16]
        );
        let ours: Vec<f32> = levels.iter().flatten().flatten().copied().collect();
        let cos = floats(&pyr["cosine"]);
        let d = max_abs_diff(&ours, &cos);
        assert!(d < 1e-5, "{name}: patch cosines differ by {d}");
        // The embeddings themselves, through the model's batch path.
        let (rgb, _, _) = load_rgb(&parity(&format!("images/{name}.png")));
        let frame = RgbRegion::full(&rgb, w, h).unwrap();
        let patches = gamap::perception::pyramid::Pyramid::new(w, h, 3).patches();
        let mut batch = vec![0f32; patches.len() * 3 * 224 * 224];
        for (p, out) in patches.iter().zip(batch.chunks_mut(3 * 224 * 224)) {
            let region = frame.crop(p.x0, p.y0, p.width(), p.height()).unwrap();
            model()
                .preprocessor()
                .preprocess_into(&region, out)
                .unwrap();
        }
        let emb = model().encode_pixels(&batch, patches.len()).unwrap();
        let d = max_abs_diff(&emb, &floats(&pyr["image_embeds"]));
        assert!(d < 1e-5, "{name}: patch embeddings differ by {d}");

        if name != "render_640x480" {
            continue;
        }
        // Hand-indexed pixels of the 640×480 frame: reference patch indices (level 1 = 0,
        // level 2 = 1..4, level 3 = 5..20) of the patches containing each pixel.
        let at = |patch: usize, ch: usize| cos[patch * c + ch];
        let cases = [
            ((0usize, 0usize), [0usize, 1, 5]),
            ((639, 479), [0, 4, 20]),
            ((320, 240), [0, 4, 15]), // L2 row 1 col 1; L3 row 2 col 2
            ((159, 120), [0, 1, 9]),  // L2 row 0 col 0; L3 row 1 col 0
            ((480, 119), [0, 2, 8]),  // L2 row 0 col 1; L3 row 0 col 3
        ];
        for ((u, v), idx) in cases {
            for ch in 0..c {
                let expect = idx.iter().map(|&p| at(p, ch)).sum::<f32>() / 3.0;
                let got = out.image.at(ch, v * w + u);
                assert!(
                    (got - expect).abs() < 1e-5,
                    "pixel ({u},{v}) channel {ch}: {got} vs {expect}"
                );
            }
        }
        // Max over levels, the ablation.
        let mut max = PatchScorer::new(model(), 3, LevelAggregation::Max);
        max.set_attributes(&attribute_set(&phrases)).unwrap();
        let (rgb, _, _) = load_rgb(&parity(&format!("images/{name}.png")));
        let out = max.score(&observation(rgb, w, h)).unwrap();
        let expect = [0usize, 4, 15]
            .iter()
            .map(|&p| at(p, 2))
            .fold(f32::MIN, f32::max);
        assert!((out.image.at(2, 240 * w + 320) - expect).abs() < 1e-5);
    }
}

#[test]
fn gradcam_graph_matches_pytorch_autograd() {
    let r = reference();
    let m = model();
    let phrases = phrases(&r);
    let refs: Vec<&str> = phrases.iter().map(String::as_str).collect();
    let texts = m.text_embeddings(&refs).unwrap();
    let texts: Vec<&[f32]> = texts.iter().map(|t| &t[..]).collect();
    let names = r["gradcam"]["images"].as_array().unwrap();
    let rel_max = r["gradcam"]["relevance_max"].as_f64().unwrap() as f32;
    let expected_cos = floats(&r["gradcam"]["cosine"]);
    let expected_rel = floats(&r["gradcam"]["relevance"]);
    let (c, g) = (phrases.len(), 7);
    for (n, name) in names.iter().enumerate() {
        let (rgb, w, h) = load_rgb(&parity(&format!("images/{}.png", name.as_str().unwrap())));
        let mut pixels = vec![0f32; 3 * 224 * 224];
        m.preprocessor()
            .preprocess_into(&RgbRegion::full(&rgb, w, h).unwrap(), &mut pixels)
            .unwrap();
        let cam = m.gradcam(&pixels, 1, &texts).unwrap();
        assert_eq!((cam.channels, cam.grid), (c, g));
        let d = max_abs_diff(&cam.cosine, &expected_cos[n * c..(n + 1) * c]);
        assert!(d < 1e-5, "{name}: Grad-CAM cosine differs by {d}");
        let per = c * g * g;
        let d = max_abs_diff(&cam.relevance, &expected_rel[n * per..(n + 1) * per]);
        assert!(
            d < 1e-5 * rel_max,
            "{name}: relevance differs by {d} (max {rel_max})"
        );
    }
}

#[test]
fn gradient_scorer_spreads_each_cosine_over_its_normalised_relevance() {
    let r = reference();
    let phrases = phrases(&r);
    let (c, g) = (phrases.len(), 7);
    let (rgb, w, h) = load_rgb(&parity("images/render_640x480.png"));
    let mut scorer = GradientScorer::new(model()).unwrap();
    scorer.set_attributes(&attribute_set(&phrases)).unwrap();
    assert_eq!(scorer.name(), "gradient");
    let out = scorer.score(&observation(rgb, w, h)).unwrap();
    assert!(out.pyramid.is_none());
    let cos = floats(&r["gradcam"]["cosine"]);
    let rel = floats(&r["gradcam"]["relevance"]);
    for ch in 0..c {
        let map = &rel[ch * g * g..(ch + 1) * g * g];
        let max = map.iter().copied().fold(0.0, f32::max);
        let norm = |i: usize, j: usize| cos[ch] * map[i * g + j] / max;
        // Corners lie outside the 224-px centre crop's grid centres: nearest cell.
        assert!((out.image.at(ch, 0) - norm(0, 0)).abs() < 1e-5);
        assert!((out.image.at(ch, w * h - 1) - norm(6, 6)).abs() < 1e-5);
        // Pixel (320, 240): resized x = 320.5·298/640 − 37 = 112.23 → grid 3.0073; y grid
        // 240.5·7/480 − ½ = 3.0073: bilinear over cells (3..4) × (3..4).
        let gx = (320.5 * 298.0 / 640.0 - 37.0) * 7.0 / 224.0 - 0.5;
        let gy = 240.5 * 7.0 / 480.0 - 0.5;
        let (tx, ty) = ((gx - 3.0) as f32, (gy - 3.0) as f32);
        let top = norm(3, 3) * (1.0 - tx) + norm(3, 4) * tx;
        let bottom = norm(4, 3) * (1.0 - tx) + norm(4, 4) * tx;
        let expect = top * (1.0 - ty) + bottom * ty;
        assert!(
            (out.image.at(ch, 240 * w + 320) - expect).abs() < 1e-5,
            "channel {ch}"
        );
        // No pixel exceeds the cosine's magnitude.
        assert!(
            out.image
                .channel(ch)
                .iter()
                .all(|s| s.abs() <= cos[ch].abs() + 1e-6)
        );
    }
}

#[test]
fn categorical_scorer_averages_its_prompt_templates() {
    let m = model();
    let mut scorer = CategoricalScorer::new(m.clone(), 1, LevelAggregation::Average);
    assert_eq!(scorer.name(), "categorical");
    scorer
        .set_attributes(&gamap::agent::category_attribute(
            gamap::task::Category::TvMonitor,
        ))
        .unwrap();
    let prompts: Vec<String> = gamap::perception::patch::PROMPT_TEMPLATES
        .iter()
        .map(|t| t.replace("{}", "tv monitor"))
        .collect();
    assert_eq!(prompts[0], "a photo of a tv monitor.");
    let refs: Vec<&str> = prompts.iter().map(String::as_str).collect();
    let raw = m.encode_phrases(&refs).unwrap();
    let mut mean = vec![0f32; 64];
    for e in raw.chunks(64) {
        let n = e.iter().map(|x| x * x).sum::<f32>().sqrt();
        for (m, x) in mean.iter_mut().zip(e) {
            *m += x / n;
        }
    }
    let n = mean.iter().map(|x| x * x).sum::<f32>().sqrt();
    let expect: Vec<f32> = mean.iter().map(|x| x / n).collect();
    assert_eq!(scorer.text_embeddings().len(), 1);
    assert!(max_abs_diff(&scorer.text_embeddings()[0], &expect) < 1e-6);
    // One level: every pixel has the whole frame's score.
    let (rgb, w, h) = load_rgb(&parity("images/synthetic_500x375.png"));
    let out = scorer.score(&observation(rgb, w, h)).unwrap();
    let frame = out.pyramid.as_ref().unwrap()[0][0][0];
    assert!(out.image.channel(0).iter().all(|s| *s == frame));
}

#[test]
fn one_model_is_shared_and_text_embeddings_are_cached() {
    let (a, b) = (model(), model());
    assert!(Arc::ptr_eq(&a, &b));
    let e1 = a.text_embeddings(&["chair seat"]).unwrap();
    let e2 = b.text_embeddings(&["chair seat", "chair seat"]).unwrap();
    assert!(Arc::ptr_eq(&e1[0], &e2[0]) && Arc::ptr_eq(&e2[0], &e2[1]));
    let norm = e1[0].iter().map(|x| x * x).sum::<f32>().sqrt();
    assert!((norm - 1.0).abs() < 1e-6);
}

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("clip-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A copy of the tiny model with its manifest edited.
fn edited_model(name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let d = scratch(name);
    for f in ["image.onnx", "text.onnx", "gradient.onnx", "tokenizer.json"] {
        std::fs::copy(tiny_dir().join(f), d.join(f)).unwrap();
    }
    let toml = std::fs::read_to_string(tiny_dir().join("model.toml")).unwrap();
    std::fs::write(d.join("model.toml"), edit(toml)).unwrap();
    d
}

#[test]
fn model_errors_name_the_file_and_say_what_to_do() {
    // A directory with only the manifest.
    let d = scratch("missing");
    std::fs::copy(tiny_dir().join("model.toml"), d.join("model.toml")).unwrap();
    let err = ClipModel::load(&d, 1, Precision::Fp32)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(&d.join("image.onnx").display().to_string()),
        "{err}"
    );
    assert!(err.contains("gamap models fetch clip-missing"), "{err}");
    // No directory at all, through the config's resolution: a path is a missing folder...
    let err = gamap::perception::clip::resolve_model_dir("/no/such/clip-vit-b32")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("/no/such/clip-vit-b32 does not exist") && err.contains("registry name"),
        "{err}"
    );
    // ... and a registry name that was never fetched says how to fetch it.
    let err = gamap::perception::clip::resolve_model_dir("clip-vit-b32")
        .unwrap_err()
        .to_string();
    assert!(err.contains("gamap models fetch clip-vit-b32"), "{err}");

    // A manifest input name the graph does not have.
    let d = edited_model("badname", |t| {
        t.replace("input = \"pixel_values\"", "input = \"pixels\"")
    });
    let err = ClipModel::load(&d, 1, Precision::Fp32)
        .unwrap_err()
        .to_string();
    assert!(err.contains("image.onnx"), "{err}");
    assert!(
        err.contains("'pixels'") && err.contains("'pixel_values'"),
        "{err}"
    );
    assert!(err.contains("fix model.toml"), "{err}");

    // A wrong embedding width.
    let d = edited_model("baddim", |t| {
        t.replace("embedding_dim = 64", "embedding_dim = 512")
    });
    let err = ClipModel::load(&d, 1, Precision::Fp32)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("[N, 512]") && err.contains("image_embeds"),
        "{err}"
    );

    // No gradient graph: the gradient scorer refuses with a way out; int8 likewise.
    let d = edited_model("nograd", |t| {
        let cut = t.find("[gradient]").unwrap();
        let rest = &t[cut..];
        let end = rest.find("[provenance]").unwrap();
        format!("{}{}", &t[..cut], &rest[end..])
    });
    let m = Arc::new(ClipModel::load(&d, 1, Precision::Fp32).unwrap());
    let err = GradientScorer::new(m).err().unwrap().to_string();
    assert!(
        err.contains("no [gradient] section") && err.contains("scorer = \"patch\""),
        "{err}"
    );
    let err = ClipModel::load(&d, 1, Precision::Int8)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no [int8] section"), "{err}");
}

#[test]
fn zero_size_and_malformed_frames_are_refused() {
    let mut scorer = PatchScorer::new(model(), 3, LevelAggregation::Average);
    let err = scorer
        .score(&observation(vec![0; 8 * 8 * 3], 8, 8))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("set_attributes"),
        "scoring before set_attributes: {err}"
    );
    scorer
        .set_attributes(&attribute_set(&["chair".to_string()]))
        .unwrap();
    let err = scorer
        .score(&observation(Vec::new(), 0, 0))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("0×0") && err.contains("at least one pixel"),
        "{err}"
    );
    let err = scorer
        .score(&observation(vec![0; 10], 4, 4))
        .unwrap_err()
        .to_string();
    assert!(err.contains("48"), "{err}");
    let err = scorer
        .score(&observation(vec![0; 3 * 3 * 3], 3, 3))
        .unwrap_err()
        .to_string();
    assert!(err.contains("too small for 3 pyramid levels"), "{err}");
}

#[test]
fn a_missing_onnxruntime_is_one_sentence_from_the_cli() {
    let out_dir = scratch("noort");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gamap"))
        .args(["score", "--image"])
        .arg(parity("images/square_224.png"))
        .args(["--target", "chair", "--model"])
        .arg(tiny_dir())
        .arg("--out")
        .arg(&out_dir)
        .env("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("ORT_DYLIB_PATH is /nonexistent/libonnxruntime.so but no such file exists"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn score_cli_writes_heat_maps_and_the_pyramid() {
    let out_dir = scratch("score-cli");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gamap"))
        .args(["score", "--image"])
        .arg(parity("images/render_640x480.png"))
        .args(["--target", "chair", "--levels", "2", "--method", "both"])
        .args(["--affordances", "1", "--geometric", "2", "--model"])
        .arg(tiny_dir())
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for method in ["patch", "gradient"] {
        for attr in ["sitting", "chair_backrest", "chair_seat"] {
            for suffix in ["", "_blend"] {
                let f = out_dir.join(format!("{method}_{attr}{suffix}.png"));
                assert!(stdout.contains(&f.display().to_string()), "{stdout}");
                let img = image::open(&f).unwrap();
                assert_eq!((img.width(), img.height()), (640, 480));
            }
        }
    }
    // The pyramid (patch scorer only): 1 + 4 patches with the paper's boxes, 3 scores each,
    // equal to the library's scores for the same attributes.
    assert!(!out_dir.join("gradient_pyramid.json").exists());
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("patch_pyramid.json")).unwrap())
            .unwrap();
    let patches = json["patches"].as_array().unwrap();
    assert_eq!(patches.len(), 5);
    assert_eq!(patches[0]["bbox"], serde_json::json!([0, 0, 640, 480]));
    assert_eq!(patches[4]["bbox"], serde_json::json!([320, 240, 640, 480]));
    let attrs = AttributeSet::curated(gamap::task::Category::Chair, 1, 2).unwrap();
    let mut scorer = PatchScorer::new(model(), 2, LevelAggregation::Average);
    scorer.set_attributes(&attrs).unwrap();
    let (rgb, w, h) = load_rgb(&parity("images/render_640x480.png"));
    let lib = scorer.score(&observation(rgb, w, h)).unwrap();
    let lib: Vec<f32> = lib
        .pyramid
        .unwrap()
        .into_iter()
        .flatten()
        .flatten()
        .collect();
    let cli: Vec<f32> = patches.iter().flat_map(|p| floats(&p["scores"])).collect();
    assert!(max_abs_diff(&lib, &cli) < 1e-6);
    let grid = image::open(out_dir.join("patch_pyramid_chair_seat.png")).unwrap();
    assert_eq!((grid.width(), grid.height()), (2 * 640 + 8, 480));
}

/// Per step: patches scored, the comparison scorer and its channels, detected, channels.
type StepSummary = (Option<usize>, Option<(String, usize)>, bool, usize);

#[derive(Default)]
struct Traces {
    steps: Vec<StepSummary>,
    privileged: bool,
}

impl gamap::eval::runner::StepObserver for Traces {
    fn on_step(
        &mut self,
        _o: &Observation,
        t: &gamap::agent::StepTrace,
        agent: &gamap::agent::Agent,
        _truth: &gamap::sim::env::Privileged<'_>,
    ) {
        self.steps.push((
            t.scores
                .as_ref()
                .and_then(|s| s.pyramid.as_ref())
                .map(|p| p.iter().map(Vec::len).sum()),
            t.compare_scores
                .as_ref()
                .map(|c| (c.scorer.clone(), c.output.image.channels)),
            t.detection.is_some(),
            t.scores.as_ref().map_or(0, |s| s.image.channels),
        ));
        self.privileged |= agent.is_privileged();
    }
}

#[test]
fn the_agent_runs_on_clip_with_both_scorers_and_zero_shot_detection() {
    use gamap::config::{Config, DetectorKind};
    use gamap::perception::{PerceptionBackend, ScorerKind};
    let set = gamap::sim::episode::load_split("val-mini").unwrap();
    let episode = set.episode("1004-0").unwrap();
    let mut config = Config::default();
    config.perception.backend = PerceptionBackend::Clip;
    config.perception.model = tiny_dir().display().to_string();
    config.perception.scorer = ScorerKind::Both;
    config.detector.kind = DetectorKind::ZeroShot;
    // Cosines never reach 2: nothing is detected, so the episode explores for its few steps.
    config.detector.threshold = Some(2.0);
    config.sim.max_steps = 3;
    let mut traces = Traces::default();
    let run = gamap::eval::runner::run_episode(&config, &set, episode, Some(&mut traces)).unwrap();
    assert!(!run.record.metrics.success);
    assert!(
        !traces.privileged,
        "CLIP perception and zero-shot detection read no ground truth"
    );
    assert_eq!(traces.steps.len(), 3);
    for (patches, compare, detected, channels) in &traces.steps {
        assert_eq!(*patches, Some(21));
        assert_eq!(*channels, 4);
        assert_eq!(compare.as_ref(), Some(&("gradient".to_string(), 4)));
        assert!(!detected);
    }
}

/// The pyramid cache (the map scorer and the zero-shot detector share one frame's patch
/// embeddings) answers only for the exact frame and level count, and its answers equal a fresh
/// encoding.
#[test]
fn the_pyramid_cache_returns_exactly_what_a_fresh_encoding_gives() {
    // A private model, so other tests' frames cannot be in its cache.
    let model = Arc::new(ClipModel::load(&tiny_dir(), 2, Precision::Fp32).unwrap());
    let r = reference();
    let phrases = phrases(&r);
    let (rgb, w, h) = load_rgb(&parity("images/render_640x480.png"));
    let mut patch = PatchScorer::new(model.clone(), 3, LevelAggregation::Average);
    patch.set_attributes(&attribute_set(&phrases)).unwrap();
    assert!(model.cached_pyramid(&rgb, w, h, 3).is_none());
    let (first, _) = patch.score_rgb(&rgb, w, h).unwrap();
    let cached = model
        .cached_pyramid(&rgb, w, h, 3)
        .expect("the frame is cached");
    assert_eq!(cached.len(), 21 * model.embedding_dim());
    // Another level count or another frame is not answered from this entry.
    assert!(model.cached_pyramid(&rgb, w, h, 2).is_none());
    let mut other = rgb.clone();
    other[0] ^= 1;
    assert!(model.cached_pyramid(&other, w, h, 3).is_none());
    // A second scorer with other texts on the cached frame equals its uncached result.
    let mut name = CategoricalScorer::new(model.clone(), 3, LevelAggregation::Average);
    name.set_attributes(&attribute_set(&["chair".to_string()]))
        .unwrap();
    let obs = observation(rgb.clone(), w, h);
    let hit = name.score(&obs).unwrap();
    model.clear_pyramid_cache();
    let miss = name.score(&obs).unwrap();
    assert_eq!(hit.pyramid, miss.pyramid);
    assert_eq!(hit.image.channel(0), miss.image.channel(0));
    // And the first scorer's cached rerun is bit-identical to its first run.
    let (again, _) = patch.score_rgb(&rgb, w, h).unwrap();
    assert_eq!(again.pyramid, first.pyramid);
}

#[test]
fn grad_cam_localisation_without_a_gradient_graph_is_refused_in_one_sentence() {
    use gamap::config::Config;
    use gamap::perception::DetectionLocalisation;
    use gamap::task::Category;

    let d = edited_model("nogradient", |t| {
        let start = t.find("[gradient]").unwrap();
        let end = t.find("[provenance]").unwrap();
        format!("{}{}", &t[..start], &t[end..])
    });
    let mut config = Config::default();
    config.perception.model = d.display().to_string();
    config.detector.threshold = Some(0.5);
    config.detector.negatives.clear();
    config.detector.localisation = DetectionLocalisation::Patch;
    let attributes = AttributeSet::curated(Category::Chair, 1, 3).unwrap();
    // The whole patch needs no gradient graph...
    assert!(
        gamap::agent::ZeroShotDetector::from_config(&config, Category::Chair, &attributes).is_ok()
    );
    // ... Grad-CAM does, and the refusal says what to change.
    config.detector.localisation = DetectionLocalisation::GradCam;
    let err = gamap::agent::ZeroShotDetector::from_config(&config, Category::Chair, &attributes)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        err.contains("localisation = \"patch\"")
            && err.contains("[gradient]")
            && err.contains(&d.display().to_string()),
        "{err}"
    );
}
