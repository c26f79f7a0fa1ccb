//! Scene files: built-in houses exported as HM3D-shaped folders and read back must render as
//! the native houses do (the issue's round-trip bounds), glTF files nobody here wrote (Debian's
//! assimp-testmodels) load or are refused with a sentence, and each bad input names itself.

use std::path::{Path, PathBuf};

use gamap::geometry::Pose2;
use gamap::sim::env::SimConfig;
use gamap::sim::episode::{EpisodeSet, load_split};
use gamap::sim::export::{TextureFiles, export_house};
use gamap::sim::house::generate_house;
use gamap::sim::render::{BakeParams, Frame, MeshRenderer, PrimitiveRenderer, ViewRenderer};
use gamap::sim::scene::file::{ReadOptions, SceneFileError, load_scene, resolve_scene};
use gamap::sim::scene::mesh::{TextureImage, UpAxis};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gamap-scenes-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Where Debian's assimp-testmodels package puts its glTF 2.0 files (scripts/test.sh installs
/// it; GAMAP_ASSIMP_MODELS points elsewhere).
fn assimp_models() -> PathBuf {
    let dir = std::env::var_os("GAMAP_ASSIMP_MODELS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/share/assimp/models/glTF2"));
    assert!(
        dir.is_dir(),
        "{} is missing: install Debian's assimp-testmodels (scripts/test.sh does) or set GAMAP_ASSIMP_MODELS",
        dir.display()
    );
    dir
}

/// The poses of a house's episodes in a split: each start, turned four ways, and each goal's
/// first view point facing the goal.
fn poses_of(set: &EpisodeSet, scene_id: &str) -> Vec<Pose2> {
    let mut out = Vec::new();
    for e in set.episodes.iter().filter(|e| e.scene_id == scene_id) {
        let start = e.start_pose();
        for k in 0..4 {
            out.push(Pose2::new(
                start.x,
                start.y,
                start.yaw + f64::from(k) * std::f64::consts::FRAC_PI_2,
            ));
        }
        for g in set.goals(e) {
            let goal = gamap::sim::episode::habitat_to_world(g.position);
            if let Some(v) = g.view_points.first() {
                let p = gamap::sim::episode::habitat_to_world(v.agent_state.position);
                let yaw = (goal.y - p.y).atan2(goal.x - p.x);
                out.push(Pose2::new(p.x, p.y, yaw));
            }
        }
    }
    out
}

#[derive(Default)]
struct Agreement {
    depth_valid: usize,
    depth_within_1mm: usize,
    pixels: usize,
    instance_equal: usize,
    squared_error: f64,
}

impl Agreement {
    fn add(&mut self, native: &Frame, file: &Frame) {
        for (a, b) in native.depth.iter().zip(&file.depth) {
            if *a > 0.0 || *b > 0.0 {
                self.depth_valid += 1;
                if *a > 0.0 && *b > 0.0 && (a - b).abs() <= 1e-3 {
                    self.depth_within_1mm += 1;
                }
            }
        }
        self.pixels += native.instance.len();
        self.instance_equal += native
            .instance
            .iter()
            .zip(&file.instance)
            .filter(|(a, b)| a == b)
            .count();
        self.squared_error += native
            .rgb
            .iter()
            .zip(&file.rgb)
            .map(|(a, b)| (f64::from(*a) - f64::from(*b)).powi(2))
            .sum::<f64>();
    }

    fn psnr(&self) -> f64 {
        let mse = self.squared_error / (3 * self.pixels) as f64;
        10.0 * (255.0f64 * 255.0 / mse).log10()
    }
}

#[test]
fn exported_houses_render_like_the_native_houses() {
    let set = load_split("val-mini").unwrap();
    let dir = temp_dir("roundtrip");
    let config = SimConfig::default();
    let mut total = Agreement::default();
    for seed in [1004u64, 1008] {
        let scene_id = format!("gamap/house-{seed}");
        let house = generate_house(seed);
        let folder = dir.join(format!("{seed:05}-house-{seed}"));
        let written = export_house(
            &house.scene,
            &format!("house-{seed}"),
            &folder,
            &BakeParams::default(),
            &TextureFiles::Png,
        )
        .unwrap();
        let scene = load_scene(&written.render, ReadOptions::default()).unwrap();
        // The semantic files beside the .glb make it an HM3D scene: Z up, instances from the
        // texture-coded semantic mesh.
        assert!(matches!(
            scene.instances,
            gamap::sim::scene::mesh::InstanceSource::SemanticMesh { .. }
        ));
        let file = MeshRenderer::new(&scene);
        let native = PrimitiveRenderer::new(&house.scene);
        let poses = poses_of(&set, &scene_id);
        assert!(poses.len() >= 8, "house {seed} has {} poses", poses.len());
        let (mut a, mut b) = (Frame::new(640, 480), Frame::new(640, 480));
        // The export's semantic mesh shares the render geometry, so the renderer labels pixels
        // from the render pass; rasterizing it on its own (HM3D's case) must agree exactly.
        let separate = MeshRenderer::with_separate_semantic_pass(&scene);
        let mut c = Frame::new(640, 480);
        // Occlusion culling skips only hidden clusters: every pixel keeps its depth, and only
        // exact depth ties may resolve to another triangle.
        let every_cluster = MeshRenderer::new(&scene).with_occlusion_culling(false);
        let mut d = Frame::new(640, 480);
        let mut house_total = Agreement::default();
        let mut profile = gamap::sim::render::FrameProfile::default();
        for pose in &poses {
            native.render_agent_view(&config, pose, 0.0, &mut a);
            file.render_profiled(
                &config.intrinsics(),
                &gamap::geometry::camera_from_agent(pose, config.camera_height, 0.0),
                config.depth_range(),
                &mut b,
                Some(&mut profile),
            );
            separate.render_agent_view(&config, pose, 0.0, &mut c);
            every_cluster.render_agent_view(&config, pose, 0.0, &mut d);
            assert!(b.instance == c.instance && b.rgb == c.rgb, "pose {pose:?}");
            assert!(
                b.depth == d.depth,
                "pose {pose:?}: occlusion culling changed a depth"
            );
            let ties = b
                .instance
                .iter()
                .zip(&d.instance)
                .filter(|(x, y)| x != y)
                .count();
            assert!(
                ties * 10_000 <= b.instance.len(),
                "pose {pose:?}: {ties} pixels differ"
            );
            house_total.add(&a, &b);
            total.add(&a, &b);
        }
        assert!(
            profile.clusters_occluded > 0,
            "house {seed}: no cluster was hidden, so the culling went untested"
        );
        eprintln!(
            "house {seed}: {} poses, depth {:.4}, instances {:.4}, PSNR {:.1} dB",
            poses.len(),
            house_total.depth_within_1mm as f64 / house_total.depth_valid as f64,
            house_total.instance_equal as f64 / house_total.pixels as f64,
            house_total.psnr()
        );
    }
    let depth = total.depth_within_1mm as f64 / total.depth_valid as f64;
    let instances = total.instance_equal as f64 / total.pixels as f64;
    assert!(
        depth >= 0.999,
        "depth within 1 mm on {depth:.5} of valid pixels"
    );
    assert!(
        instances >= 0.995,
        "instance ids equal on {instances:.5} of pixels"
    );
    assert!(total.psnr() >= 25.0, "RGB PSNR {:.2} dB", total.psnr());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn exported_episodes_read_back_from_the_official_layout() {
    let set = load_split("val-mini").unwrap();
    let dir = temp_dir("episodes");
    let renamed = set.with_scene_ids(|old| format!("gamap/val-mini/{}.glb", &old[6..]));
    let split = dir.join("val-mini").join("val-mini.json.gz");
    renamed.save_dataset(&split).unwrap();
    // The split file holds no episodes, as habitat's releases; the content files hold them.
    let head = EpisodeSet::load(&split).unwrap();
    assert!(head.episodes.is_empty());
    assert!(dir.join("val-mini/content/house-1004.json.gz").is_file());
    let back = EpisodeSet::load_dataset(&split).unwrap();
    // Merged ids are `<content file>/<id>` (content files number episodes per scene).
    let mut ids: Vec<_> = back.episodes.iter().map(|e| e.episode_id.clone()).collect();
    let mut want: Vec<_> = set
        .episodes
        .iter()
        .map(|e| format!("{}/{}", &e.scene_id[6..], e.episode_id))
        .collect();
    ids.sort();
    want.sort();
    assert_eq!(ids, want);
    for e in &back.episodes {
        let (_, id) = e.episode_id.split_once('/').unwrap();
        let original = set.episode(id).unwrap();
        assert_eq!(e.start_position, original.start_position);
        assert_eq!(back.goals(e), set.goals(original));
        assert!(e.scene_id.starts_with("gamap/val-mini/house-"));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn sentence(e: &SceneFileError) -> String {
    let s = e.to_string();
    assert!(!s.contains('\n'), "one line: {s}");
    s
}

#[test]
fn each_bad_scene_input_is_one_sentence_naming_the_problem() {
    let dir = temp_dir("bad");
    let house = generate_house(1004);
    let params = BakeParams {
        texel_m: 0.05,
        ..BakeParams::default()
    };
    let good = export_house(
        &house.scene,
        "h",
        &dir.join("good"),
        &params,
        &TextureFiles::Png,
    )
    .unwrap();

    // A truncated GLB.
    let cut = dir.join("cut");
    std::fs::create_dir_all(&cut).unwrap();
    let bytes = std::fs::read(&good.render).unwrap();
    std::fs::write(cut.join("h.glb"), &bytes[..bytes.len() / 2]).unwrap();
    let e = load_scene(&cut.join("h.glb"), ReadOptions::default()).unwrap_err();
    assert!(sentence(&e).contains("truncated"), "{e}");

    // A semantic mesh without its table.
    let lone = dir.join("lone");
    std::fs::create_dir_all(&lone).unwrap();
    std::fs::copy(&good.render, lone.join("h.glb")).unwrap();
    std::fs::copy(&good.semantic, lone.join("h.semantic.glb")).unwrap();
    let e = load_scene(&lone.join("h.glb"), ReadOptions::default()).unwrap_err();
    assert!(sentence(&e).contains("h.semantic.txt"), "{e}");

    // An unknown required extension.
    let ext = dir.join("ext.gltf");
    std::fs::write(
        &ext,
        r#"{"asset":{"version":"2.0"},"extensionsUsed":["EXT_meshopt_compression"],"extensionsRequired":["EXT_meshopt_compression"]}"#,
    )
    .unwrap();
    let e = load_scene(&ext, ReadOptions::default()).unwrap_err();
    assert!(sentence(&e).contains("EXT_meshopt_compression"), "{e}");

    // A missing texture.
    let tex = dir.join("tex.gltf");
    let one_triangle = base64_triangle();
    std::fs::write(
        &tex,
        format!(
            r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],
            "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0,"TEXCOORD_0":1}},"material":0}}]}}],
            "materials":[{{"pbrMetallicRoughness":{{"baseColorTexture":{{"index":0}}}}}}],
            "textures":[{{"source":0}}],"images":[{{"uri":"wall%20paper.png"}}],
            "buffers":[{{"byteLength":60,"uri":"data:application/octet-stream;base64,{one_triangle}"}}],
            "bufferViews":[{{"buffer":0,"byteLength":36}},{{"buffer":0,"byteOffset":36,"byteLength":24}}],
            "accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
                         {{"bufferView":1,"componentType":5126,"count":3,"type":"VEC2"}}]}}"#
        ),
    )
    .unwrap();
    let e = load_scene(&tex, ReadOptions::default()).unwrap_err();
    assert!(
        matches!(e, SceneFileError::MissingResource { .. })
            && sentence(&e).contains("wall paper.png"),
        "{e}"
    );
    // The same file with the image beside it loads, with the texture decoded.
    image::RgbImage::from_pixel(2, 2, image::Rgb([200, 10, 10]))
        .save(dir.join("wall paper.png"))
        .unwrap();
    let scene = load_scene(&tex, ReadOptions::default()).unwrap();
    assert_eq!(scene.render.triangles.len(), 1);
    assert_eq!(scene.render.textures[0].texel(1, 1), [200, 10, 10, 255]);

    // A buffer outside the scene's folder, and a primitive naming an accessor that is not
    // there (the glTF crate's validator would index it unchecked).
    let outside = dir.join("outside.gltf");
    std::fs::write(
        &outside,
        r#"{"asset":{"version":"2.0"},"buffers":[{"byteLength":4,"uri":"../../etc/passwd"}]}"#,
    )
    .unwrap();
    let e = load_scene(&outside, ReadOptions::default()).unwrap_err();
    assert!(sentence(&e).contains("not a relative path inside"), "{e}");
    let dangling = dir.join("dangling.gltf");
    std::fs::write(
        &dangling,
        r#"{"asset":{"version":"2.0"},"meshes":[{"primitives":[{"attributes":{"POSITION":5}}]}]}"#,
    )
    .unwrap();
    let e = load_scene(&dangling, ReadOptions::default()).unwrap_err();
    assert!(sentence(&e).contains("accessor 5"), "{e}");

    // An episode whose scene is not under the scenes folder.
    let e = resolve_scene(
        &dir,
        "data/scene_datasets/hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb",
    )
    .unwrap_err();
    let s = sentence(&e);
    assert!(
        s.contains("TEEsavR23oF") && s.contains("--scenes-dir"),
        "{s}"
    );
    assert_eq!(
        resolve_scene(&dir, "data/scene_datasets/good/h.glb").unwrap(),
        good.render
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// One triangle (0,0,0), (1,0,0), (0,1,0) with UVs, as base64 of 36 + 24 little-endian bytes.
fn base64_triangle() -> String {
    use base64::Engine as _;
    let floats: [f32; 15] = [
        0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0,
    ];
    let bytes: Vec<u8> = floats.iter().flat_map(|f| f.to_le_bytes()).collect();
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

fn gltf_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let p = entry.path();
        if p.is_dir() {
            out.extend(gltf_files(&p));
        } else if p.extension().is_some_and(|e| e == "gltf" || e == "glb") {
            out.push(p);
        }
    }
    out.sort();
    out
}

#[test]
fn gltf_files_written_elsewhere_load_or_are_refused_with_a_reason() {
    let root = assimp_models();
    let files = gltf_files(&root);
    assert!(
        files.len() >= 40,
        "{} glTF files under {}",
        files.len(),
        root.display()
    );
    let (mut loaded, mut refused) = (0, 0);
    for f in &files {
        match load_scene(
            f,
            ReadOptions {
                up: Some(UpAxis::Y),
            },
        ) {
            Ok(scene) => {
                loaded += 1;
                scene.validate().unwrap();
            }
            Err(e) => {
                refused += 1;
                let s = sentence(&e);
                assert!(
                    s.contains(&*f.file_name().unwrap().to_string_lossy()),
                    "{s}"
                );
            }
        }
    }
    eprintln!("{loaded} loaded, {refused} refused of {}", files.len());
    // Files that are valid glTF 2.0 load with their triangles and textures.
    for (good, triangles) in [
        ("BoxTextured-glTF-Binary/BoxTextured.glb", 12),
        ("BoxTextured-glTF/BoxTextured.gltf", 12),
        ("BoxTextured-glTF-Embedded/BoxTextured.gltf", 12),
    ] {
        let scene = load_scene(&root.join(good), ReadOptions::default()).unwrap();
        assert_eq!(scene.render.triangles.len(), triangles, "{good}");
        assert_eq!(scene.render.textures.len(), 1, "{good}");
    }
    let engine = load_scene(
        &root.join("2CylinderEngine-glTF-Binary/2CylinderEngine.glb"),
        ReadOptions::default(),
    )
    .unwrap();
    assert!(engine.render.triangles.len() > 10_000);
    assert!(engine.objects.len() > 10, "one object per node with a mesh");
    // Files built to be wrong are refused, each for its own reason.
    for (bad, reason) in [
        ("IndexOutOfRange/IndexOutOfRange.gltf", "index"),
        ("MissingBin/BoxTextured.gltf", "buffer 0"),
        (
            "BoxWithInfinites-glTF-Binary/BoxWithInfinites.glb",
            "not a finite point",
        ),
        ("draco/2CylinderEngine.gltf", "KHR_draco_mesh_compression"),
    ] {
        let e = load_scene(&root.join(bad), ReadOptions::default()).unwrap_err();
        assert!(sentence(&e).contains(reason), "{bad}: {e}");
    }
}

#[test]
fn texture_samplers_are_read_as_habitats_importer_reads_them() {
    use gamap::sim::scene::mesh::{Filter, Sampler};
    let root = assimp_models();
    let sampler_of = |file: &str| {
        let scene = load_scene(&root.join(file), ReadOptions::default()).unwrap();
        scene.render.textures[0].sampler
    };
    // Khronos' sample models: LINEAR / NEAREST_MIPMAP_LINEAR, no sampler at all (Magnum then
    // reads linear with linear mip selection), LINEAR / LINEAR.
    assert_eq!(
        sampler_of("BoxTextured-glTF/BoxTextured.gltf"),
        Sampler {
            magnify: Filter::Linear,
            minify: Filter::Nearest,
            mipmap: Some(Filter::Linear),
        }
    );
    assert_eq!(
        sampler_of("BoxTexcoords-glTF/boxTexcoords.gltf"),
        Sampler::TRILINEAR
    );
    assert_eq!(
        sampler_of("textureTransform/TextureTransformTest.gltf"),
        Sampler::default()
    );
    // gamap's exporter writes each texture's own sampler, and they read back.
    let mut scene = load_scene(
        &root.join("BoxTextured-glTF-Binary/BoxTextured.glb"),
        ReadOptions::default(),
    )
    .unwrap();
    let first = scene.render.textures[0].clone();
    let samplers = [
        Sampler::default(),
        Sampler::TRILINEAR,
        Sampler {
            magnify: Filter::Nearest,
            minify: Filter::Linear,
            mipmap: Some(Filter::Nearest),
        },
    ];
    scene.render.textures = samplers
        .iter()
        .map(|&sampler| TextureImage {
            sampler,
            ..first.clone()
        })
        .collect();
    // The loader numbers textures as materials use them: one material per texture.
    let material = scene.render.materials[0].clone();
    scene.render.materials = (0..samplers.len())
        .map(|i| gamap::sim::scene::mesh::FlatMaterial {
            texture: Some(i),
            ..material.clone()
        })
        .collect();
    for (t, m) in scene.render.triangle_materials.iter_mut().enumerate() {
        *m = (t % samplers.len()) as u32;
    }
    let glb = gamap::sim::export::glb_bytes(&scene);
    let read =
        gamap::sim::scene::file::read_gltf_bytes(&glb, None, Path::new("box.glb"), UpAxis::Z)
            .unwrap();
    let back: Vec<Sampler> = read.mesh.textures.iter().map(|t| t.sampler).collect();
    assert_eq!(back, samplers);
}

#[test]
fn a_textured_box_from_elsewhere_renders_its_texture() {
    // BoxTextured is a unit cube (Y up) with the Cesium logo on each face: from 2 m away on
    // the -Y side (world), the face shows the logo's several colours and has depth ~1.5 m.
    let root = assimp_models();
    let scene = load_scene(
        &root.join("BoxTextured-glTF-Binary/BoxTextured.glb"),
        ReadOptions::default(),
    )
    .unwrap();
    let (lo, hi) = scene.render.bounds().unwrap();
    let centre = [0, 1, 2].map(|k| f64::from(lo[k] + hi[k]) / 2.0);
    let renderer = MeshRenderer::new(&scene);
    let config = SimConfig {
        camera_height: 0.0,
        ..SimConfig::default()
    };
    let pose = Pose2::new(centre[0], centre[1] - 2.0, std::f64::consts::FRAC_PI_2);
    let mut frame = Frame::new(640, 480);
    renderer.render_agent_view(&config, &pose, centre[2], &mut frame);
    let centre_px = 240 * 640 + 320;
    let half = f64::from(hi[1] - lo[1]) / 2.0;
    assert!(
        (f64::from(frame.depth[centre_px]) - (2.0 - half)).abs() < 1e-3,
        "depth {} at the centre",
        frame.depth[centre_px]
    );
    let mut colours: Vec<[u8; 3]> = frame
        .rgb
        .chunks_exact(3)
        .zip(&frame.depth)
        .filter(|(_, d)| **d > 0.0)
        .map(|(c, _)| [c[0], c[1], c[2]])
        .collect();
    colours.sort_unstable();
    colours.dedup();
    assert!(
        colours.len() > 20,
        "{} distinct colours on the face",
        colours.len()
    );
}

/// Binomial's encoder, which scripts/basisu.sh installs (scripts/test.sh runs it first): its
/// absence is a failure, not a skip, so the Basis path is never passed untested.
fn basis_encoder(uastc: bool) -> gamap::sim::export::BasisEncoder {
    let encoder = gamap::sim::export::BasisEncoder::find(uastc);
    let runs = std::process::Command::new(&encoder.program)
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        runs,
        "the Basis Universal encoder {} does not run: install it with scripts/basisu.sh",
        encoder.program.display()
    );
    encoder
}

/// RGB PSNR of two RGBA8 images of one size.
fn rgba_psnr(a: &[u8], b: &[u8]) -> f64 {
    let (mut se, mut n) = (0.0f64, 0usize);
    for (p, q) in a.chunks_exact(4).zip(b.chunks_exact(4)) {
        for k in 0..3 {
            se += (f64::from(p[k]) - f64::from(q[k])).powi(2);
        }
        n += 3;
    }
    10.0 * (255.0f64.powi(2) / (se / n as f64).max(1e-12)).log10()
}

#[test]
fn basis_textures_read_back_as_binomials_own_transcoder_unpacks_them() {
    use gamap::sim::export::basis_glb_of_pages;
    use gamap::sim::scene::file::read_gltf_bytes;
    // A real page: house 1004's baked textures at 4 cm texels.
    let baked = gamap::sim::render::bake_scene(
        &generate_house(1004).scene,
        "house-1004",
        &BakeParams {
            texel_m: 0.04,
            page_size: 512,
            ..BakeParams::default()
        },
    );
    let page = &baked.render.textures[0];
    let dir = temp_dir("basis-unpack");
    for (uastc, faithful_db) in [(false, 28.0), (true, 38.0)] {
        let encoder = basis_encoder(uastc);
        let basis = encoder.encode(page).unwrap();
        assert!(basis.starts_with(b"sB"), "a .basis file");
        // Through the loader: the scene's render mesh as HM3D's .basis.glb, read back.
        let mut one_page = baked.clone();
        one_page.render.textures.truncate(1);
        // The file asks for mip-maps, but a one-level Basis page is all habitat-sim uploads.
        one_page.render.textures[0].sampler = gamap::sim::scene::mesh::Sampler::TRILINEAR;
        one_page.render.materials.iter_mut().for_each(|m| {
            m.texture = m.texture.filter(|&t| t == 0);
        });
        let glb = basis_glb_of_pages(&one_page, vec![basis.clone()]);
        let read =
            read_gltf_bytes(&glb, None, Path::new("house-1004.basis.glb"), UpAxis::Z).unwrap();
        let ours = &read.mesh.textures[0];
        assert_eq!((ours.width, ours.height), (page.width, page.height));
        assert_eq!(ours.sampler.mipmap, None, "level 0 only");
        assert_eq!(ours.sampler.minify, gamap::sim::scene::mesh::Filter::Linear);
        // The encoder's own transcoder, to RGBA32, level 0.
        let file = dir.join(format!("page-{uastc}.basis"));
        std::fs::write(&file, &basis).unwrap();
        let status = std::process::Command::new(&encoder.program)
            .current_dir(&dir)
            .args(["-unpack", "-no_ktx"])
            .arg(&file)
            .output()
            .unwrap();
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stdout)
        );
        let unpacked = dir.join(format!("page-{uastc}_unpacked_rgb_RGBA32_0_0000.png"));
        let reference = image::open(&unpacked).unwrap().to_rgba8();
        let same = ours
            .rgba
            .chunks_exact(4)
            .zip(reference.as_raw().chunks_exact(4))
            .filter(|(a, b)| a[..3] == b[..3])
            .count();
        let total = (page.width * page.height) as usize;
        let to_source = rgba_psnr(&ours.rgba, &page.rgba);
        eprintln!(
            "{}: {same} of {total} texels as Binomial's transcoder, {to_source:.1} dB to the source page, {} bytes",
            if uastc { "UASTC" } else { "ETC1S" },
            basis.len()
        );
        assert_eq!(same, total, "texels that differ from Binomial's own unpack");
        assert!(to_source > faithful_db, "{to_source:.1} dB");
    }
    // No encoder: one sentence that says how to get one.
    let missing = gamap::sim::export::BasisEncoder {
        program: dir.join("no-such-basisu"),
        uastc: false,
    };
    let e = missing.encode(page).unwrap_err().to_string();
    assert!(
        e.contains("no-such-basisu") && e.contains("scripts/basisu.sh"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_house_exported_with_basis_textures_renders_like_the_png_export() {
    let set = load_split("val-mini").unwrap();
    let config = SimConfig::default();
    let house = generate_house(1004);
    let poses = poses_of(&set, "gamap/house-1004");
    let dir = temp_dir("basis-roundtrip");
    let params = BakeParams {
        texel_m: 0.02,
        page_size: 2048,
        ..BakeParams::default()
    };
    let native = PrimitiveRenderer::new(&house.scene);
    let mut psnr = Vec::new();
    for (name, textures) in [
        ("png", TextureFiles::Png),
        ("etc1s", TextureFiles::Basis(basis_encoder(false))),
        ("uastc", TextureFiles::Basis(basis_encoder(true))),
    ] {
        let written = export_house(
            &house.scene,
            "house-1004",
            &dir.join(name),
            &params,
            &textures,
        )
        .unwrap();
        assert_eq!(
            written.render.to_string_lossy().ends_with(".basis.glb"),
            name != "png"
        );
        let scene = load_scene(&written.render, ReadOptions::default()).unwrap();
        let file = MeshRenderer::new(&scene);
        let mut total = Agreement::default();
        let (mut a, mut b) = (Frame::new(640, 480), Frame::new(640, 480));
        for pose in &poses {
            native.render_agent_view(&config, pose, 0.0, &mut a);
            file.render_agent_view(&config, pose, 0.0, &mut b);
            total.add(&a, &b);
        }
        eprintln!(
            "house 1004, {name} textures: PSNR {:.1} dB over {} poses",
            total.psnr(),
            poses.len()
        );
        psnr.push(total.psnr());
    }
    // The issue's bound for a file round trip, and within a dB of the lossless export.
    for &p in &psnr[1..] {
        assert!(p >= 25.0 && p >= psnr[0] - 1.0, "{psnr:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
