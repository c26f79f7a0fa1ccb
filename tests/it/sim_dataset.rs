//! `gamap sim dataset`: determinism, counts, and label fractions checked by hand.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use gamap::geometry::patch_bounds;
use gamap::sim::dataset::{
    DatasetError, DatasetSpec, PatchRecord, crop_region, make_view, validate, write_dataset,
};
use gamap::sim::house::generate_house;
use gamap::sim::nav::NavGrid;
use gamap::sim::render::{Frame, PrimitiveRenderer};
use gamap::sim::scene::{InstanceId, PartKind};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gamap-dataset-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn spec() -> DatasetSpec {
    DatasetSpec::new(vec![3, 4], 2, 3, 64, 11)
}

fn records(dir: &Path) -> Vec<PatchRecord> {
    std::fs::read_to_string(dir.join("patches.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// The frame of view `view` of house `seed`, rendered again the way the dataset does.
fn frame_of(spec: &DatasetSpec, seed: u64, view: usize) -> (gamap::sim::house::House, Frame) {
    let house = generate_house(seed);
    let renderer = PrimitiveRenderer::new(&house.scene);
    let nav = NavGrid::build(&house.scene, spec.camera.nav);
    let mut frame = Frame::new(spec.camera.width, spec.camera.height);
    make_view(spec, &house, &renderer, &nav, view, &mut frame);
    (house, frame)
}

#[test]
fn dataset_is_deterministic_counted_and_labelled_exactly() {
    let spec = spec();
    let (a, b) = (temp_dir("a"), temp_dir("b"));
    let sa = write_dataset(&spec, &a, "test", false, &|_| {}).unwrap();
    let sb = write_dataset(&spec, &b, "test", false, &|_| {}).unwrap();
    assert_eq!(sa, sb);
    assert_eq!(sa.patches, 2 * 2 * (1 + 4 + 16));
    assert_eq!(sa.views, 4);

    // Same seed → identical JSONL and PNG bytes.
    for name in ["patches.jsonl", "views.jsonl"] {
        assert_eq!(
            std::fs::read(a.join(name)).unwrap(),
            std::fs::read(b.join(name)).unwrap(),
            "{name}"
        );
    }
    let recs = records(&a);
    assert_eq!(recs.len(), sa.patches);
    for r in &recs {
        let pa = std::fs::read(a.join(&r.file)).unwrap();
        assert_eq!(pa, std::fs::read(b.join(&r.file)).unwrap(), "{}", r.file);
        let img = image::load_from_memory(&pa).unwrap();
        assert_eq!((img.width(), img.height()), (64, 64));
        // Fractions are shares of one region: non-negative, summing to at most 1.
        for set in [
            &r.parts,
            &r.categories,
            &r.object_parts,
            &r.patch_parts,
            &r.patch_categories,
        ] {
            assert!(set.values().all(|f| *f > 0.0 && *f <= 1.0));
            assert!(set.values().sum::<f64>() <= 1.0 + 1e-9, "{r:?}");
        }
    }
    // Every labelled pixel of an object has a part: the (category, part) shares add up to the
    // category shares.
    for r in &recs {
        let mut by_cat: BTreeMap<&str, f64> = BTreeMap::new();
        for (k, v) in &r.object_parts {
            *by_cat.entry(k.split('/').next().unwrap()).or_default() += v;
        }
        assert_eq!(by_cat.len(), r.categories.len());
        for (k, v) in &r.categories {
            assert!((by_cat[k.as_str()] - v).abs() < 1e-9, "{k}");
        }
    }
    // Ordered by house, view, level, patch; level k has 4^(k-1) patches.
    let keys: Vec<_> = recs
        .iter()
        .map(|r| (r.house, r.view, r.level, r.patch))
        .collect();
    let mut sorted = keys.clone();
    sorted.sort();
    assert_eq!(keys, sorted);
    for level in 1..=3 {
        let n = recs.iter().filter(|r| r.level == level).count();
        assert_eq!(n, 4 * (1 << (2 * (level - 1))));
    }

    // A different seed gives different views.
    let c = temp_dir("c");
    let mut other = spec.clone();
    other.seed = 12;
    write_dataset(&other, &c, "test", false, &|_| {}).unwrap();
    assert_ne!(
        std::fs::read(a.join("views.jsonl")).unwrap(),
        std::fs::read(c.join("views.jsonl")).unwrap()
    );

    // Hand check on house 4, view 1.
    let (house, frame) = frame_of(&spec, 4, 1);
    let (w, h) = (frame.width as usize, frame.height as usize);
    let level1 = recs
        .iter()
        .find(|r| r.house == 4 && r.view == 1 && r.level == 1)
        .unwrap();
    // Level 1: the whole-patch fractions are the frame's label histogram.
    let mut parts: BTreeMap<String, usize> = BTreeMap::new();
    let mut cats: BTreeMap<String, usize> = BTreeMap::new();
    for i in 0..w * h {
        if let Some(p) = PartKind::from_id(frame.part[i]) {
            *parts.entry(p.name().into()).or_default() += 1;
        }
        if let Some(inst) = house.scene.instance(InstanceId(frame.instance[i])) {
            *cats.entry(inst.category.name().into()).or_default() += 1;
        }
    }
    let hist = |m: BTreeMap<String, usize>| -> BTreeMap<String, f64> {
        m.into_iter()
            .map(|(k, v)| (k, v as f64 / (w * h) as f64))
            .collect()
    };
    // (serde_json reads floats back to within an ulp, not always bit-exactly.)
    let close = |a: &BTreeMap<String, f64>, b: &BTreeMap<String, f64>| {
        assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
        for (k, v) in a {
            assert!((v - b[k]).abs() < 1e-12, "{k}: {v} vs {}", b[k]);
        }
    };
    close(&level1.patch_parts, &hist(parts));
    close(&level1.patch_categories, &hist(cats));
    assert_eq!(level1.bounds, [0, 640, 0, 480]);

    // A level-3 patch (row 2, col 1: x 160..320, y 240..360): the image shows the CLIP
    // centre crop, so its fractions weight each pixel by its overlap with that rectangle.
    let r = recs
        .iter()
        .find(|r| r.house == 4 && r.view == 1 && r.level == 3 && r.patch == 9)
        .unwrap();
    assert_eq!((r.row, r.col), (2, 1));
    assert_eq!(patch_bounds(w, h, 4, 2, 1), (240, 360, 160, 320));
    assert_eq!(r.bounds, [160, 320, 240, 360]);
    let local = crop_region(160, 120, 64);
    let rect = [
        160.0 + local[0],
        160.0 + local[1],
        240.0 + local[2],
        240.0 + local[3],
    ];
    for (a, b) in r.crop.iter().zip(&rect) {
        assert!((a - b).abs() < 1e-9);
    }
    let overlap = |lo: f64, hi: f64, p: usize| (hi.min(p as f64 + 1.0) - lo.max(p as f64)).max(0.0);
    let mut by_part: BTreeMap<String, f64> = BTreeMap::new();
    let mut total = 0.0;
    let mut mean_r = 0.0;
    for y in 240..360 {
        for x in 160..320 {
            let wgt = overlap(rect[0], rect[1], x) * overlap(rect[2], rect[3], y);
            total += wgt;
            mean_r += wgt * f64::from(frame.rgb[3 * (y * w + x)]);
            if let Some(p) = PartKind::from_id(frame.part[y * w + x]) {
                *by_part.entry(p.name().into()).or_default() += wgt;
            }
        }
    }
    assert!((total - (rect[1] - rect[0]) * (rect[3] - rect[2])).abs() < 1e-6);
    let by_part: BTreeMap<String, f64> = by_part
        .into_iter()
        .filter(|(_, v)| *v > 0.0)
        .map(|(k, v)| (k, v / total))
        .collect();
    assert_eq!(
        r.parts.keys().collect::<Vec<_>>(),
        by_part.keys().collect::<Vec<_>>()
    );
    for (k, v) in &by_part {
        assert!((r.parts[k] - v).abs() < 1e-9, "{k}: {} vs {v}", r.parts[k]);
    }
    // The saved image is the area average of that rectangle: compare the mean red level.
    let img = image::open(a.join(&r.file)).unwrap().to_rgb8();
    let img_mean = img.pixels().map(|p| f64::from(p[0])).sum::<f64>() / (64.0 * 64.0);
    assert!(
        (img_mean - mean_r / total).abs() < 0.6,
        "{img_mean} vs {}",
        mean_r / total
    );

    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn evaluation_houses_and_bad_specs_are_refused() {
    let mut s = spec();
    s.houses = vec![5, 1003];
    let err = validate(&s, false).unwrap_err();
    assert!(matches!(err, DatasetError::EvalHouse(1003)));
    assert!(err.to_string().contains("--allow-eval-houses"), "{err}");
    assert!(validate(&s, true).is_ok());
    s.houses = vec![5];
    s.levels = 0;
    assert!(validate(&s, false).is_err());
}
