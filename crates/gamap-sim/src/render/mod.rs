//! CPU rasterizer: RGB with lighting and procedural textures, z-depth, instance and part labels.
//!
//! Two passes per frame, single-threaded (the harness parallelises across episodes):
//! 1. Visibility ([`raster`]): the scene is tessellated once in [`PrimitiveRenderer::new`]; each frame
//!    culls primitives by bounding sphere, transforms their vertices to the camera, clips
//!    against the near plane and a guard band, and rasterizes with exact integer edge
//!    functions at pixel centres, keeping `1/z` (affine in screen space, so the stored z-depth
//!    is exact for the triangle's plane) and the triangle id.
//! 2. Deferred shading ([`shade`]): each pixel is shaded once from its world point, the
//!    primitive's procedural material in its local frame and a fixed light rig.

mod bake;
mod mesh;
mod raster;
mod shade;
#[cfg(test)]
mod tests;
mod textured;

use std::fmt;

use image::{ImageBuffer, Luma, RgbImage};
use nalgebra::{Isometry3, Point3};

use crate::scene::{Scene, Texture};
use gamap_task::geometry::{Intrinsics, Pose2, camera_from_agent};
use gamap_task::task::embodiment::SimConfig;

use mesh::Mesh;
use raster::{CamVert, NO_TRI, View};
use shade::{PrimShade, SrgbLut};

pub use bake::{BakeParams, bake_scene};
pub use textured::{FrameProfile, MeshRenderer};

/// The sensor's range is a setting the agent shares: it lives with the task's vocabulary.
pub use gamap_task::task::embodiment::DepthRange;

/// One rendered observation plus its exact label buffers. All buffers are row-major,
/// `width × height` pixels.
#[derive(Clone)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// RGB8, 3 bytes per pixel.
    pub rgb: Vec<u8>,
    /// Z-depth in metres; 0 where no surface or outside the [`DepthRange`].
    pub depth: Vec<f32>,
    /// `InstanceId.0` of the visible surface; 0 = none. Ignores the depth range.
    pub instance: Vec<u16>,
    /// `PartKind::id()` of the visible surface; 0 = none. Ignores the depth range.
    pub part: Vec<u16>,
    /// Per-pixel visible triangle between the two passes (kept to avoid reallocating).
    tri: Vec<u32>,
    /// Camera-frame vertices of the last render (kept to avoid reallocating).
    verts: Vec<CamVert>,
    /// `1/z` of a second raster pass (a scene file's semantic mesh).
    scratch_inv_z: Vec<f32>,
    /// Occlusion-culling tiles and cluster order of the scene-file renderer.
    occlusion: raster::Occlusion,
    /// The same for a separate semantic mesh's raster pass.
    semantic_occlusion: raster::Occlusion,
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Frame")
            .field("width", &self.width)
            .field("height", &self.height)
            .finish_non_exhaustive()
    }
}

impl PartialEq for Frame {
    /// Frames are equal when their images and labels are (depth compared bitwise).
    fn eq(&self, other: &Self) -> bool {
        self.width == other.width
            && self.height == other.height
            && self.rgb == other.rgb
            && self.instance == other.instance
            && self.part == other.part
            && self.depth.len() == other.depth.len()
            && self
                .depth
                .iter()
                .zip(&other.depth)
                .all(|(a, b)| a.to_bits() == b.to_bits())
    }
}

fn pixel_count(width: u32, height: u32) -> usize {
    width as usize * height as usize
}

impl Frame {
    /// A black frame with no surfaces.
    pub fn new(width: u32, height: u32) -> Frame {
        let n = pixel_count(width, height);
        Frame {
            width,
            height,
            rgb: vec![0; 3 * n],
            depth: vec![0.0; n],
            instance: vec![0; n],
            part: vec![0; n],
            tri: vec![NO_TRI; n],
            verts: Vec::new(),
            scratch_inv_z: Vec::new(),
            occlusion: raster::Occlusion::default(),
            semantic_occlusion: raster::Occlusion::default(),
        }
    }

    /// Resizes every buffer to `width × height` (contents unspecified until rendered).
    fn resize(&mut self, width: u32, height: u32) {
        let n = pixel_count(width, height);
        self.width = width;
        self.height = height;
        self.rgb.resize(3 * n, 0);
        self.depth.resize(n, 0.0);
        self.instance.resize(n, 0);
        self.part.resize(n, 0);
        self.tri.resize(n, NO_TRI);
    }

    /// Blanks the frame: black, no depth, no labels.
    fn clear(&mut self) {
        self.rgb.fill(0);
        self.depth.fill(0.0);
        self.instance.fill(0);
        self.part.fill(0);
        self.tri.fill(NO_TRI);
    }

    fn gray16(&self, data: Vec<u16>) -> ImageBuffer<Luma<u16>, Vec<u16>> {
        ImageBuffer::from_raw(self.width, self.height, data)
            .unwrap_or_else(|| ImageBuffer::new(self.width, self.height))
    }

    /// The colour image.
    pub fn rgb_image(&self) -> RgbImage {
        RgbImage::from_raw(self.width, self.height, self.rgb.clone())
            .unwrap_or_else(|| RgbImage::new(self.width, self.height))
    }

    /// Depth in millimetres (rounded, saturating at 65535), 0 = invalid.
    pub fn depth_mm_image(&self) -> ImageBuffer<Luma<u16>, Vec<u16>> {
        self.gray16(
            self.depth
                .iter()
                .map(|d| (d * 1000.0).round().clamp(0.0, 65535.0) as u16)
                .collect(),
        )
    }

    /// Instance labels as a 16-bit image.
    pub fn instance_image(&self) -> ImageBuffer<Luma<u16>, Vec<u16>> {
        self.gray16(self.instance.clone())
    }

    /// Part labels as a 16-bit image.
    pub fn part_image(&self) -> ImageBuffer<Luma<u16>, Vec<u16>> {
        self.gray16(self.part.clone())
    }

    /// Depth for viewing: near bright yellow through orange and purple to dark blue at the
    /// farthest valid depth in the frame; invalid pixels black.
    pub fn depth_colormap_image(&self) -> RgbImage {
        let far = self.depth.iter().copied().fold(0.0f32, f32::max).max(1e-3);
        const STOPS: [[f32; 3]; 5] = [
            [252.0, 255.0, 164.0],
            [249.0, 142.0, 9.0],
            [188.0, 55.0, 84.0],
            [87.0, 16.0, 110.0],
            [20.0, 11.0, 52.0],
        ];
        let mut img = RgbImage::new(self.width, self.height);
        for (px, d) in img.pixels_mut().zip(&self.depth) {
            if *d > 0.0 {
                let t = (d / far).clamp(0.0, 1.0) * 3.999;
                let k = t as usize;
                let f = t - k as f32;
                let c = [0, 1, 2]
                    .map(|i| (STOPS[k][i] + (STOPS[k + 1][i] - STOPS[k][i]) * f).round() as u8);
                px.0 = c;
            }
        }
        img
    }

    /// Label buffer for viewing: a distinct hashed colour per id, 0 black. Returns a black
    /// image when `labels` does not hold `width × height` values.
    pub fn label_colormap_image(labels: &[u16], width: u32, height: u32) -> RgbImage {
        let mut img = RgbImage::new(width, height);
        if labels.len() != pixel_count(width, height) {
            return img;
        }
        for (px, l) in img.pixels_mut().zip(labels) {
            if *l != 0 {
                let mut h = u32::from(*l).wrapping_mul(0x9E37_79B9);
                h ^= h >> 16;
                h = h.wrapping_mul(0x85EB_CA6B);
                h ^= h >> 13;
                // Keep every channel above 48 so no label looks like "nothing".
                px.0 = [0, 8, 16].map(|s| 48 + ((h >> s) & 0xFF) as u8 % 208);
            }
        }
        img
    }
}

/// What renders a camera view into a [`Frame`]: the built-in houses' [`PrimitiveRenderer`] and the
/// scene files' [`MeshRenderer`].
pub trait ViewRenderer {
    /// Renders the view of a camera at `world_from_camera` (OpenCV axes) into `frame`,
    /// resizing it to the intrinsics' size.
    fn render_into(
        &self,
        intrinsics: &Intrinsics,
        world_from_camera: &Isometry3<f64>,
        depth_range: DepthRange,
        frame: &mut Frame,
    );

    /// Renders the agent's camera standing at `pose` on a floor at height `floor_z` (0 in the
    /// built-in houses; scene files have floors at several heights), with `sensor`'s intrinsics,
    /// camera height and depth range, into `frame`, which must be of the sensor's size: the one
    /// set-up of the sensor, used by the simulator, the dataset, `gamap sim render` and the
    /// render benchmark.
    fn render_agent_view(&self, sensor: &SimConfig, pose: &Pose2, floor_z: f64, frame: &mut Frame) {
        self.render_into(
            &sensor.intrinsics(),
            &camera_from_agent(pose, floor_z + sensor.camera_height, 0.0),
            sensor.depth_range(),
            frame,
        );
    }
}

impl ViewRenderer for PrimitiveRenderer {
    fn render_into(
        &self,
        intrinsics: &Intrinsics,
        world_from_camera: &Isometry3<f64>,
        depth_range: DepthRange,
        frame: &mut Frame,
    ) {
        self.render(intrinsics, world_from_camera, depth_range, frame);
    }
}

impl ViewRenderer for MeshRenderer {
    fn render_into(
        &self,
        intrinsics: &Intrinsics,
        world_from_camera: &Isometry3<f64>,
        depth_range: DepthRange,
        frame: &mut Frame,
    ) {
        self.render(intrinsics, world_from_camera, depth_range, frame);
    }
}

/// A scene tessellated once, ready to render from any camera.
pub struct PrimitiveRenderer {
    mesh: Mesh,
    shade: Vec<PrimShade>,
    lut: SrgbLut,
}

impl fmt::Debug for PrimitiveRenderer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PrimitiveRenderer")
            .field("primitives", &self.shade.len())
            .field("triangles", &self.mesh.tris.len())
            .finish_non_exhaustive()
    }
}

impl PrimitiveRenderer {
    /// Tessellates every primitive of `scene` (boxes 12 triangles, cylinders a 16-sided
    /// prism, ellipsoids a 12×8 UV sphere). Primitives with non-finite or negative sizes or
    /// poses are skipped.
    pub fn new(scene: &Scene) -> PrimitiveRenderer {
        PrimitiveRenderer {
            mesh: Mesh::build(scene),
            shade: scene.primitives.iter().map(PrimShade::new).collect(),
            lut: SrgbLut::new(),
        }
    }

    /// Number of triangles of the tessellated scene.
    pub fn triangle_count(&self) -> usize {
        self.mesh.tris.len()
    }

    /// Renders the view of a camera at `world_from_camera` (OpenCV axes) into `frame`,
    /// resizing it to the intrinsics' size. Invalid intrinsics (non-positive or non-finite
    /// focal lengths) or a non-finite pose give a blank frame.
    pub fn render(
        &self,
        intrinsics: &Intrinsics,
        world_from_camera: &Isometry3<f64>,
        depth_range: DepthRange,
        frame: &mut Frame,
    ) {
        let Some(view) = visibility_pass(&self.mesh, intrinsics, world_from_camera, false, frame)
        else {
            read_misses(frame, depth_range);
            return;
        };
        self.shade_pass(&view, world_from_camera, depth_range, true, frame);
        read_misses(frame, depth_range);
    }

    /// The shading pass. `paint_step` = interpolate paint's broad mottling between pixels a
    /// few apart (always on when rendering; off gives the per-pixel reference for tests).
    fn shade_pass(
        &self,
        view: &View,
        world_from_camera: &Isometry3<f64>,
        range: DepthRange,
        paint_step: bool,
        frame: &mut Frame,
    ) {
        let r = world_from_camera.rotation.to_rotation_matrix();
        let m = r.matrix();
        let col = |j: usize| [m[(0, j)] as f32, m[(1, j)] as f32, m[(2, j)] as f32];
        let (rx, ry, rz) = (col(0), col(1), col(2));
        let c = [
            view.centre.x as f32,
            view.centre.y as f32,
            view.centre.z as f32,
        ];
        let (fx, fy) = (view.fx as f32, view.fy as f32);
        let (cx, cy) = (view.cx as f32, view.cy as f32);
        let inv_f = 1.0 / fx.min(fy);
        let w = view.width;
        let dx = [rx[0] / fx, rx[1] / fx, rx[2] / fx];
        for y in 0..view.height {
            let yn = (y as f32 - cy) / fy;
            // World ray direction at x = 0 (z-component 1 in camera); `dx` is its step.
            let d0 = [0, 1, 2].map(|i| rz[i] + ry[i] * yn - rx[i] * cx / fx);
            let row = y * w..(y + 1) * w;
            let rows = Rows {
                tri: &frame.tri[row.clone()],
                depth: &mut frame.depth[row.clone()],
                inst: &mut frame.instance[row.clone()],
                part: &mut frame.part[row.clone()],
                rgb: &mut frame.rgb[3 * row.start..3 * row.end],
            };
            let ray = RowRay { c, d0, dx, inv_f };
            self.shade_row(&ray, range, paint_step, rows);
        }
    }

    /// Shades one image row in runs of pixels that see the same triangle, so everything that
    /// depends only on the triangle (material, frame, flat normal, key light) is set up once
    /// per run rather than per pixel.
    fn shade_row(&self, ray: &RowRay, range: DepthRange, paint_step: bool, rows: Rows<'_>) {
        let Rows {
            tri,
            depth,
            inst,
            part,
            rgb,
        } = rows;
        let w = tri.len();
        let mut x0 = 0;
        while x0 < w {
            let t = tri[x0];
            let mut x1 = x0 + 1;
            while x1 < w && tri[x1] == t {
                x1 += 1;
            }
            let run = x0..x1;
            x0 = x1;
            let found = self
                .mesh
                .tris
                .get(t as usize)
                .and_then(|tr| Some((tr, self.shade.get(tr.prim as usize)?)));
            let Some((tr, ps)) = found else {
                // NO_TRI: black and unlabelled (depth is already 0).
                inst[run.clone()].fill(0);
                part[run.clone()].fill(0);
                rgb[3 * run.start..3 * run.end].fill(0);
                continue;
            };
            inst[run.clone()].fill(ps.instance);
            part[run.clone()].fill(ps.part);
            let rgb = &mut rgb[3 * run.start..3 * run.end];
            let depth = &mut depth[run.clone()];
            // Ray at the run's first pixel and its step, world and local frames.
            let xs = run.start as f32;
            let d = [0, 1, 2].map(|i| ray.d0[i] + ray.dx[i] * xs);
            let ld = ps.rot_to_local(d);
            let ldx = ps.rot_to_local(ray.dx);
            let lc = ps.to_local(ray.c);
            let run_shade = RunRay {
                d,
                dx: ray.dx,
                ld,
                ldx,
                lc,
                inv_f: ray.inv_f,
            };
            if tr.smooth {
                shade_smooth_run(&self.lut, ps, tr, &run_shade, range, depth, rgb);
            } else if paint_step && ps.texture == Texture::Paint {
                // Walls and ceilings: most pixels of a frame.
                paint_loop(&self.lut, ps, tr, &run_shade, range, depth, rgb);
            } else {
                shade_flat_run(&self.lut, ps, tr, &run_shade, range, depth, rgb);
            }
        }
    }
}

/// The visibility pass both renderers share: sizes `frame` to the intrinsics, then
/// rasterizes `mesh`, leaving 1/z in `frame.depth` (0 = nothing) and triangle ids in
/// `frame.tri`. `None` when there is nothing to shade: unusable intrinsics or pose (the frame
/// is blanked) or a frame without pixels.
fn visibility_pass(
    mesh: &Mesh,
    intrinsics: &Intrinsics,
    world_from_camera: &Isometry3<f64>,
    occlusion_culling: bool,
    frame: &mut Frame,
) -> Option<View> {
    if frame.width != intrinsics.width || frame.height != intrinsics.height {
        frame.resize(intrinsics.width, intrinsics.height);
    }
    let Some(view) = camera_view(intrinsics, world_from_camera) else {
        frame.clear();
        return None;
    };
    if frame.tri.is_empty() {
        return None;
    }
    // Only the raster pass's inputs need clearing: the shading passes write every pixel of
    // the colour and label buffers.
    frame.depth.fill(0.0);
    frame.tri.fill(NO_TRI);
    if occlusion_culling {
        raster::rasterize_occluded(
            mesh,
            &view,
            &mut frame.verts,
            &mut frame.depth,
            &mut frame.tri,
            &mut frame.occlusion,
        );
    } else {
        raster::rasterize(
            mesh,
            &view,
            &mut frame.verts,
            &mut frame.depth,
            &mut frame.tri,
        );
    }
    Some(view)
}

/// The raster pass's camera, or `None` for unusable intrinsics or pose.
fn camera_view(k: &Intrinsics, world_from_camera: &Isometry3<f64>) -> Option<View> {
    let valid_k =
        [k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite()) && k.fx > 0.0 && k.fy > 0.0;
    let valid_pose = world_from_camera
        .translation
        .vector
        .iter()
        .all(|v| v.is_finite())
        && world_from_camera
            .rotation
            .coords
            .iter()
            .all(|v| v.is_finite());
    if !valid_k || !valid_pose {
        return None;
    }
    Some(View {
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
        width: k.width as usize,
        height: k.height as usize,
        camera_from_world: world_from_camera.inverse(),
        centre: Point3::from(world_from_camera.translation.vector),
    })
}

/// The world ray of one image row: camera centre, direction at x = 0 and per-pixel step.
struct RowRay {
    c: [f32; 3],
    d0: [f32; 3],
    dx: [f32; 3],
    inv_f: f32,
}

/// One row of every frame buffer.
struct Rows<'a> {
    tri: &'a [u32],
    depth: &'a mut [f32],
    inst: &'a mut [u16],
    part: &'a mut [u16],
    rgb: &'a mut [u8],
}

/// The ray of a run's first pixel and its per-pixel step, in world and primitive-local frames
/// (`lc` = camera centre in the local frame).
struct RunRay {
    d: [f32; 3],
    dx: [f32; 3],
    ld: [f32; 3],
    ldx: [f32; 3],
    lc: [f32; 3],
    inv_f: f32,
}

/// Local point of the pixel `xf` steps into the run at depth `z`.
#[inline(always)]
fn local_point(ray: &RunRay, z: f32, xf: f32) -> [f32; 3] {
    let (c, d, s) = (&ray.lc, &ray.ld, &ray.ldx);
    [
        c[0] + z * (d[0] + s[0] * xf),
        c[1] + z * (d[1] + s[1] * xf),
        c[2] + z * (d[2] + s[2] * xf),
    ]
}

/// Replaces 1/z by what the sensor reads there (the range's convention) and returns z.
#[inline(always)]
fn take_depth(dz: &mut f32, range: DepthRange) -> f32 {
    let z = 1.0 / *dz;
    *dz = range.read(z);
    z
}

/// Writes the sensor's no-return reading into the pixels no triangle covers (the raster pass
/// leaves them 0, which is already the reading of the default convention).
pub(super) fn read_misses(frame: &mut Frame, range: DepthRange) {
    let miss = range.read(f32::INFINITY);
    if miss != 0.0 {
        for (d, &t) in frame.depth.iter_mut().zip(&frame.tri) {
            if t == NO_TRI {
                *d = miss;
            }
        }
    }
}

/// Calls `$run` with the primitive's texture as a constant, so each pattern gets its own
/// specialised pixel loop (no per-pixel dispatch, constant specular terms).
macro_rules! per_texture {
    ($tex:expr, $run:ident ( $($arg:expr),* )) => {
        match $tex {
            Texture::Plain => $run($($arg,)* Texture::Plain),
            Texture::Paint => $run($($arg,)* Texture::Paint),
            Texture::Wood => $run($($arg,)* Texture::Wood),
            Texture::Fabric => $run($($arg,)* Texture::Fabric),
            Texture::Leather => $run($($arg,)* Texture::Leather),
            Texture::Tiles => $run($($arg,)* Texture::Tiles),
            Texture::Planks => $run($($arg,)* Texture::Planks),
            Texture::Carpet => $run($($arg,)* Texture::Carpet),
            Texture::Ceramic => $run($($arg,)* Texture::Ceramic),
            Texture::Metal => $run($($arg,)* Texture::Metal),
            Texture::Plastic => $run($($arg,)* Texture::Plastic),
            Texture::Screen => $run($($arg,)* Texture::Screen),
            Texture::Leaf => $run($($arg,)* Texture::Leaf),
            Texture::Soil => $run($($arg,)* Texture::Soil),
        }
    };
}

/// A run on a flat face: one normal, one texture projection, one key-light term.
fn shade_flat_run(
    lut: &SrgbLut,
    ps: &PrimShade,
    tr: &mesh::Tri,
    ray: &RunRay,
    range: DepthRange,
    depth: &mut [f32],
    rgb: &mut [u8],
) {
    per_texture!(ps.texture, flat_loop(lut, ps, tr, ray, range, depth, rgb));
}

/// Pixels between two evaluations of the broad paint mottling (linearly interpolated).
const PAINT_STEP: usize = 8;

/// [`flat_loop`] for paint, evaluating the broad mottling only every [`PAINT_STEP`] pixels
/// (it varies over tens of centimetres, many pixels) and interpolating in between.
fn paint_loop(
    lut: &SrgbLut,
    ps: &PrimShade,
    tr: &mesh::Tri,
    ray: &RunRay,
    range: DepthRange,
    depth: &mut [f32],
    rgb: &mut [u8],
) {
    let axes = shade::Axes::of(tr.local_normal);
    let (ia, ib) = axes.plane();
    let seed = shade::face_seed(ps, axes);
    let light = shade::FlatLight::new(tr.normal32, ray.d, ray.dx);
    let n = depth.len().min(rgb.len() / 3);
    // Mottling and plane coordinates at pixel k from its still-unconverted 1/z.
    let broad_at = |k: usize, inv_z: f32| {
        let q = local_point(ray, 1.0 / inv_z, k as f32);
        (shade::paint_broad(q[ia], q[ib], seed), q[ia], q[ib])
    };
    let Some(&first) = depth.first() else {
        return;
    };
    let (mut k0, mut m0) = (0, broad_at(0, first));
    while k0 < n {
        let k1 = (k0 + PAINT_STEP).min(n - 1);
        let m1 = if k1 > k0 { broad_at(k1, depth[k1]) } else { m0 };
        let end = if k1 == n - 1 { n } else { k1 };
        // Interpolate only where the span covers at most half a noise cell (grazing or
        // distant walls do not), so the linear error stays well below one grey level.
        let reach = ((m1.1 - m0.1).abs() + (m1.2 - m0.2).abs()) * shade::PAINT_BROAD_FREQ;
        let lerp = k1 > k0 && reach <= 0.5;
        let dm = if lerp {
            (m1.0 - m0.0) / (k1 - k0) as f32
        } else {
            0.0
        };
        let span = depth[k0..end]
            .iter_mut()
            .zip(rgb[3 * k0..3 * end].chunks_exact_mut(3));
        let mut m = m0.0;
        let mut xf = k0 as f32;
        for (dz, px) in span {
            let z = take_depth(dz, range);
            let q = local_point(ray, z, xf);
            let (s, t) = (q[ia], q[ib]);
            let broad = if lerp {
                m
            } else {
                shade::paint_broad(s, t, seed)
            };
            let surf = shade::paint(ps.color, s, t, seed, broad, z * ray.inv_f);
            px.copy_from_slice(&light.shade(lut, &surf, xf, z));
            xf += 1.0;
            m += dm;
        }
        (k0, m0) = (end, m1);
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)] // the run's buffers plus the constant texture
fn flat_loop(
    lut: &SrgbLut,
    ps: &PrimShade,
    tr: &mesh::Tri,
    ray: &RunRay,
    range: DepthRange,
    depth: &mut [f32],
    rgb: &mut [u8],
    tex: Texture,
) {
    let axes = shade::Axes::of(tr.local_normal);
    let light = shade::FlatLight::new(tr.normal32, ray.d, ray.dx);
    let mut xf = 0.0f32;
    for (dz, px) in depth.iter_mut().zip(rgb.chunks_exact_mut(3)) {
        let z = take_depth(dz, range);
        let q = local_point(ray, z, xf);
        let surf = shade::texture(ps, tex, q, axes, z * ray.inv_f);
        px.copy_from_slice(&light.shade(lut, &surf, xf, z));
        xf += 1.0;
    }
}

/// A run on a curved surface: analytic normal per pixel.
fn shade_smooth_run(
    lut: &SrgbLut,
    ps: &PrimShade,
    tr: &mesh::Tri,
    ray: &RunRay,
    range: DepthRange,
    depth: &mut [f32],
    rgb: &mut [u8],
) {
    let mut xf = 0.0f32;
    for (dz, px) in depth.iter_mut().zip(rgb.chunks_exact_mut(3)) {
        let z = take_depth(dz, range);
        let q = local_point(ray, z, xf);
        let nl = normalize(ps.smooth_normal(q, tr.local_normal));
        let nw = ps.to_world(nl);
        let surf = shade::texture(ps, ps.texture, q, shade::Axes::of(nl), z * ray.inv_f);
        let d = [
            ray.d[0] + ray.dx[0] * xf,
            ray.d[1] + ray.dx[1] * xf,
            ray.d[2] + ray.dx[2] * xf,
        ];
        px.copy_from_slice(&shade::light(lut, &surf, nw, normalize(d), z));
        xf += 1.0;
    }
}

#[inline]
fn normalize(v: [f32; 3]) -> [f32; 3] {
    let l2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    if l2 > 0.0 {
        let s = 1.0 / l2.sqrt();
        [v[0] * s, v[1] * s, v[2] * s]
    } else {
        [0.0, 0.0, 1.0]
    }
}
