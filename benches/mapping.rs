//! Times `Maps::update` and frontier detection on synthetic 640×480 frames (a 10 m × 14 m room, larger than the 5 m depth range so frontiers remain
//! rendered analytically from planes), printing the median and the minimum of the runs (the
//! minimum is the better estimate on a loaded, shared machine). Run with `cargo bench --bench mapping`.

use std::time::Instant;

use gamap::Observation;
use gamap::geometry::{Intrinsics, Pose2, camera_from_agent};
use gamap::mapping::{FrontierParams, GridSpec, MapParams, Maps};
use gamap::perception::ScoreImage;
use nalgebra::{Isometry3, Point2, Vector3};

const CAM_H: f64 = 0.88;

/// z-depth of the room (floor z = 0, walls x = ±5 and y = ±7), 0 outside 0.5–5 m.
fn render(k: &Intrinsics, wfc: &Isometry3<f64>) -> Vec<f32> {
    let planes = [
        (Vector3::z(), 0.0),
        (Vector3::x(), -5.0),
        (Vector3::x(), 5.0),
        (Vector3::y(), -7.0),
        (Vector3::y(), 7.0),
    ];
    let o = wfc.translation.vector;
    let mut depth = Vec::with_capacity(k.width as usize * k.height as usize);
    for v in 0..k.height {
        for u in 0..k.width {
            let d = wfc.rotation
                * Vector3::new(
                    (f64::from(u) - k.cx) / k.fx,
                    (f64::from(v) - k.cy) / k.fy,
                    1.0,
                );
            let t = planes
                .iter()
                .filter_map(|(n, off)| {
                    let den = n.dot(&d);
                    let t = (off - n.dot(&o)) / den;
                    (den.abs() > 1e-12 && t > 0.0).then_some(t)
                })
                .fold(f64::INFINITY, f64::min);
            depth.push(if (0.5..=5.0).contains(&t) {
                t as f32
            } else {
                0.0
            });
        }
    }
    depth
}

fn frames() -> Vec<(Observation, ScoreImage)> {
    let k = Intrinsics::habitat_default();
    (0..12)
        .map(|i| {
            let yaw = f64::from(i) * 30f64.to_radians();
            let pose = Pose2::new(0.1 * f64::from(i % 4), -0.1 * f64::from(i % 3), yaw);
            let wfc = camera_from_agent(&pose, CAM_H, 0.0);
            let depth = render(&k, &wfc);
            let mut s = ScoreImage::zeros(4, 640, 480);
            for (j, v) in s.data.iter_mut().enumerate() {
                *v = 0.2 + 0.1 * ((j * 7 + i as usize) % 13) as f32 / 13.0;
            }
            let obs = Observation {
                step: i as usize,
                rgb: Vec::new(),
                depth,
                depth_clip: None,
                intrinsics: k,
                pose,
                world_from_camera: wfc,
            };
            (obs, s)
        })
        .collect()
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The fastest run: on a shared machine, the closest to the code's unloaded cost.
fn min(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}

fn main() {
    let frames = frames();
    let runs = 60;
    println!("Maps::update + frontiers, 640x480 depth, 4 score channels, median of {runs} frames");
    for &(size_m, label) in &[(24.0, "480x480"), (48.0, "960x960")] {
        for stride in [1usize, 2, 3] {
            for with_scores in [true, false] {
                let mut params = MapParams::default();
                params.projection.stride = stride;
                let grid = GridSpec::centered(Point2::origin(), size_m, 0.05)
                    .expect("benchmark grid is valid");
                let mut maps = Maps::new(grid, params).expect("default params are valid");
                let fp = FrontierParams::default();
                let (mut t_up, mut t_fr) = (Vec::new(), Vec::new());
                let mut n_front = 0;
                for r in 0..runs {
                    let (obs, s) = &frames[r % frames.len()];
                    let t0 = Instant::now();
                    let rep = maps
                        .update(obs, with_scores.then_some(s))
                        .expect("synthetic frame is valid");
                    let t1 = Instant::now();
                    let f = maps.frontiers(&fp);
                    let t2 = Instant::now();
                    std::hint::black_box(&rep);
                    n_front = f.len();
                    t_up.push((t1 - t0).as_secs_f64() * 1e3);
                    t_fr.push((t2 - t1).as_secs_f64() * 1e3);
                }
                let (u, f) = (median(&t_up), median(&t_fr));
                let (um, fm) = (min(&t_up), min(&t_fr));
                println!(
                    "grid {label} stride {stride} scores {:<5}: update {u:.3} ms (min {um:.3}), frontiers {f:.3} ms (min {fm:.3}, {n_front} groups), total {:.3} ms (min {:.3})",
                    with_scores,
                    u + f,
                    um + fm
                );
            }
        }
    }
}
