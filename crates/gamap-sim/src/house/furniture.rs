//! Furniture models made of labelled parts, each in its own local frame: origin at the centre of
//! the footprint on the floor, the front facing local +X, width along local Y, Z up.
//!
//! Every builder draws its dimensions, proportions and materials per instance, so no two objects
//! look alike; parts of similar function share one material colour within an object so shape,
//! not colour, tells the parts apart.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::scene::{Material, PartKind, Shape, Texture};
use gamap_task::rng::{SimRng, derive_seed};
use gamap_task::task::Category;

/// Hands out materials with distinct noise seeds.
#[derive(Clone, Debug)]
pub(crate) struct Mats {
    base: u32,
    counter: u32,
}

impl Mats {
    pub fn new(seed: u64) -> Self {
        Self {
            base: derive_seed(seed, "house/material-seeds") as u32,
            counter: 0,
        }
    }

    /// A material whose seed no other material of this house shares (an odd multiplier is a
    /// bijection on u32, so distinct counters give distinct seeds).
    pub fn make(&mut self, texture: Texture, color: [f32; 3]) -> Material {
        self.counter = self.counter.wrapping_add(1);
        let seed = self.base ^ self.counter.wrapping_mul(0x9E37_79B1);
        let mut m = Material::new(texture, color, seed);
        m.scale = match texture {
            Texture::Wood => 0.05,
            Texture::Fabric => 0.01,
            Texture::Leaf => 0.05,
            _ => 0.1,
        };
        m
    }
}

/// Colour palettes, wide on purpose so colour does not give a category away.
pub(crate) mod palette {
    use gamap_task::rng::SimRng;

    /// HSV (h in degrees) to sRGB.
    pub fn hsv(h: f64, s: f64, v: f64) -> [f32; 3] {
        let h = h.rem_euclid(360.0) / 60.0;
        let c = v * s;
        let x = c * (1.0 - (h % 2.0 - 1.0).abs());
        let (r, g, b) = match h as u32 {
            0 => (c, x, 0.0),
            1 => (x, c, 0.0),
            2 => (0.0, c, x),
            3 => (0.0, x, c),
            4 => (x, 0.0, c),
            _ => (c, 0.0, x),
        };
        let m = v - c;
        [(r + m) as f32, (g + m) as f32, (b + m) as f32]
    }

    /// Scales a colour's brightness, clamped to [0, 1].
    pub fn shade(c: [f32; 3], f: f32) -> [f32; 3] {
        [
            (c[0] * f).clamp(0.0, 1.0),
            (c[1] * f).clamp(0.0, 1.0),
            (c[2] * f).clamp(0.0, 1.0),
        ]
    }

    pub fn wood(r: &mut SimRng) -> [f32; 3] {
        hsv(r.range(18.0, 42.0), r.range(0.3, 0.7), r.range(0.25, 0.85))
    }
    pub fn fabric(r: &mut SimRng) -> [f32; 3] {
        hsv(r.range(0.0, 360.0), r.range(0.05, 0.7), r.range(0.2, 0.9))
    }
    pub fn leather(r: &mut SimRng) -> [f32; 3] {
        if r.chance(0.5) {
            hsv(r.range(10.0, 40.0), r.range(0.3, 0.7), r.range(0.12, 0.6))
        } else {
            hsv(r.range(0.0, 360.0), r.range(0.0, 0.5), r.range(0.1, 0.85))
        }
    }
    pub fn metal(r: &mut SimRng) -> [f32; 3] {
        match r.below(4) {
            0 => hsv(45.0, r.range(0.35, 0.6), r.range(0.55, 0.8)),
            1 => hsv(0.0, 0.0, r.range(0.05, 0.2)),
            _ => hsv(
                r.range(180.0, 230.0),
                r.range(0.0, 0.08),
                r.range(0.45, 0.9),
            ),
        }
    }
    pub fn plastic(r: &mut SimRng) -> [f32; 3] {
        hsv(r.range(0.0, 360.0), r.range(0.0, 0.8), r.range(0.12, 0.95))
    }
    pub fn ceramic(r: &mut SimRng) -> [f32; 3] {
        if r.chance(0.8) {
            hsv(
                r.range(30.0, 220.0),
                r.range(0.0, 0.08),
                r.range(0.85, 0.97),
            )
        } else {
            hsv(r.range(0.0, 360.0), r.range(0.0, 0.3), r.range(0.15, 0.8))
        }
    }
    pub fn paint(r: &mut SimRng) -> [f32; 3] {
        hsv(
            r.range(0.0, 360.0),
            r.range(0.02, 0.25),
            r.range(0.72, 0.95),
        )
    }
    pub fn tile(r: &mut SimRng) -> [f32; 3] {
        hsv(r.range(0.0, 360.0), r.range(0.0, 0.35), r.range(0.35, 0.95))
    }
    pub fn leaf(r: &mut SimRng) -> [f32; 3] {
        hsv(r.range(70.0, 150.0), r.range(0.4, 0.85), r.range(0.2, 0.65))
    }
    pub fn pot(r: &mut SimRng) -> [f32; 3] {
        match r.below(4) {
            0 => hsv(r.range(12.0, 25.0), r.range(0.5, 0.75), r.range(0.45, 0.75)),
            1 => hsv(0.0, 0.0, r.range(0.8, 0.95)),
            _ => plastic(r),
        }
    }
    pub fn soil(r: &mut SimRng) -> [f32; 3] {
        hsv(r.range(20.0, 35.0), r.range(0.4, 0.7), r.range(0.1, 0.25))
    }
    pub fn screen(r: &mut SimRng) -> [f32; 3] {
        let v = r.range(0.02, 0.07);
        hsv(r.range(200.0, 240.0), 0.2, v)
    }
    pub fn bedding(r: &mut SimRng) -> [f32; 3] {
        if r.chance(0.4) {
            hsv(r.range(0.0, 360.0), r.range(0.0, 0.1), r.range(0.8, 0.97))
        } else {
            fabric(r)
        }
    }
}

/// One part of a model, in the model's local frame.
#[derive(Clone, Debug)]
pub(crate) struct Part {
    pub kind: PartKind,
    pub shape: Shape,
    pub pose: Isometry3<f64>,
    pub material: Material,
}

/// An object before placement.
#[derive(Clone, Debug)]
pub(crate) struct Model {
    pub category: Category,
    pub parts: Vec<Part>,
}

/// Local axis-aligned bounds of a shape under a pose.
pub(crate) fn shape_aabb(shape: &Shape, pose: &Isometry3<f64>) -> (Point3<f64>, Point3<f64>) {
    let h = shape.local_half_extents();
    let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for i in 0..8 {
        let sx = if i & 1 == 0 { -1.0 } else { 1.0 };
        let sy = if i & 2 == 0 { -1.0 } else { 1.0 };
        let sz = if i & 4 == 0 { -1.0 } else { 1.0 };
        let c = pose * Point3::new(sx * h.x, sy * h.y, sz * h.z);
        lo = lo.inf(&c);
        hi = hi.sup(&c);
    }
    (lo, hi)
}

fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::translation(x, y, z)
}

/// Pose of a part rotated by `rot` about `pivot`, whose centre sits at `offset` (in the rotated
/// frame) from the pivot.
fn pivoted(pivot: Vector3<f64>, rot: UnitQuaternion<f64>, offset: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(pivot + rot * offset), rot)
}

fn bx(h: [f64; 3]) -> Shape {
    Shape::Box {
        half_extents: Vector3::new(h[0], h[1], h[2]),
    }
}

fn cyl(rb: f64, rt: f64, hh: f64) -> Shape {
    Shape::Cylinder {
        radius_bottom: rb,
        radius_top: rt,
        half_height: hh,
    }
}

fn ell(r: [f64; 3]) -> Shape {
    Shape::Ellipsoid {
        radii: Vector3::new(r[0], r[1], r[2]),
    }
}

impl Model {
    fn new(category: Category) -> Self {
        Self {
            category,
            parts: Vec::new(),
        }
    }

    fn add(&mut self, kind: PartKind, shape: Shape, pose: Isometry3<f64>, material: Material) {
        self.parts.push(Part {
            kind,
            shape,
            pose,
            material,
        });
    }

    /// Axis-aligned box from `lo` to `hi` (local coordinates).
    fn add_span(&mut self, kind: PartKind, lo: [f64; 3], hi: [f64; 3], m: Material) {
        let c = [
            0.5 * (lo[0] + hi[0]),
            0.5 * (lo[1] + hi[1]),
            0.5 * (lo[2] + hi[2]),
        ];
        let h = [
            0.5 * (hi[0] - lo[0]).abs(),
            0.5 * (hi[1] - lo[1]).abs(),
            0.5 * (hi[2] - lo[2]).abs(),
        ];
        self.add(kind, bx(h), at(c[0], c[1], c[2]), m);
    }

    /// Vertical cylinder standing on `z0`, `height` tall.
    #[allow(clippy::too_many_arguments)]
    fn add_post(
        &mut self,
        kind: PartKind,
        x: f64,
        y: f64,
        z0: f64,
        height: f64,
        rb: f64,
        rt: f64,
        m: Material,
    ) {
        self.add(
            kind,
            cyl(rb, rt, height / 2.0),
            at(x, y, z0 + height / 2.0),
            m,
        );
    }

    /// Local bounds of all parts.
    pub fn aabb(&self) -> (Point3<f64>, Point3<f64>) {
        let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in &self.parts {
            let (a, b) = shape_aabb(&p.shape, &p.pose);
            lo = lo.inf(&a);
            hi = hi.sup(&b);
        }
        (lo, hi)
    }

    /// Shifts the parts so the footprint is centred on the local origin.
    fn centered(mut self) -> Self {
        let (lo, hi) = self.aabb();
        let shift = Vector3::new(-0.5 * (lo.x + hi.x), -0.5 * (lo.y + hi.y), 0.0);
        for p in &mut self.parts {
            p.pose.translation.vector += shift;
        }
        self
    }

    /// Footprint size: (depth along local X, width along local Y).
    pub fn size(&self) -> (f64, f64) {
        let (lo, hi) = self.aabb();
        (hi.x - lo.x, hi.y - lo.y)
    }

    /// Height of the top surface.
    pub fn top(&self) -> f64 {
        self.aabb().1.z
    }
}

/// Leg layout at the four corners of a `d x w` rectangle, inset by `inset`.
fn corners(d: f64, w: f64, inset: f64) -> [(f64, f64); 4] {
    let (x, y) = (d / 2.0 - inset, w / 2.0 - inset);
    [(x, y), (x, -y), (-x, y), (-x, -y)]
}

#[allow(clippy::too_many_arguments)]
fn add_legs(
    m: &mut Model,
    r: &mut SimRng,
    d: f64,
    w: f64,
    height: f64,
    thick: f64,
    mat: Material,
    mats: &mut Mats,
) {
    let round = r.chance(0.5);
    let taper = if round { r.range(0.6, 1.0) } else { 1.0 };
    for (x, y) in corners(d, w, thick / 2.0 + 0.01) {
        let mm = mats.make(mat.texture, mat.color);
        if round {
            m.add_post(
                PartKind::Leg,
                x,
                y,
                0.0,
                height,
                thick / 2.0 * taper,
                thick / 2.0,
                mm,
            );
        } else {
            m.add(
                PartKind::Leg,
                bx([thick / 2.0, thick / 2.0, height / 2.0]),
                at(x, y, height / 2.0),
                mm,
            );
        }
    }
}

/// A material with the same look as `m` but its own noise seed.
fn again(mats: &mut Mats, m: &Material) -> Material {
    let mut n = mats.make(m.texture, m.color);
    n.accent = m.accent;
    n.scale = m.scale;
    n
}

/// Chair: seat, backrest (solid or slats), four legs, optional armrests.
pub(crate) fn chair(r: &mut SimRng, mats: &mut Mats) -> Model {
    let mut m = Model::new(Category::Chair);
    let h = r.range(0.42, 0.48);
    let w = r.range(0.40, 0.52);
    let d = r.range(0.40, 0.50);
    let t = r.range(0.03, 0.07);
    let (seat_mat, leg_mat) = match r.below(4) {
        0 => {
            let c = mats.make(Texture::Wood, palette::wood(r));
            (c, c)
        }
        1 => {
            let legs = if r.chance(0.5) {
                mats.make(Texture::Metal, palette::metal(r))
            } else {
                mats.make(Texture::Wood, palette::wood(r))
            };
            (mats.make(Texture::Fabric, palette::fabric(r)), legs)
        }
        2 => {
            let c = mats.make(Texture::Plastic, palette::plastic(r));
            (c, c)
        }
        _ => (
            mats.make(Texture::Leather, palette::leather(r)),
            mats.make(Texture::Metal, palette::metal(r)),
        ),
    };
    let lt = r.range(0.025, 0.045);
    add_legs(&mut m, r, d, w, h - t, lt, leg_mat, mats);
    let sm = again(mats, &seat_mat);
    m.add_span(
        PartKind::Seat,
        [-d / 2.0, -w / 2.0, h - t],
        [d / 2.0, w / 2.0, h],
        sm,
    );
    let bh = r.range(0.35, 0.5);
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -r.range(0.0, 0.2));
    let bt = r.range(0.02, 0.05);
    let pivot = Vector3::new(-d / 2.0 + bt / 2.0, 0.0, h);
    if r.chance(0.5) {
        let mm = again(mats, &seat_mat);
        m.add(
            PartKind::Backrest,
            bx([bt / 2.0, w / 2.0, bh / 2.0]),
            pivoted(pivot, tilt, Vector3::new(0.0, 0.0, bh / 2.0)),
            mm,
        );
    } else {
        // Slat back: two posts, a top rail and vertical slats.
        let pw = r.range(0.025, 0.045);
        for s in [-1.0, 1.0] {
            let mm = again(mats, &seat_mat);
            m.add(
                PartKind::Backrest,
                bx([bt / 2.0, pw / 2.0, bh / 2.0]),
                pivoted(
                    pivot,
                    tilt,
                    Vector3::new(0.0, s * (w / 2.0 - pw / 2.0), bh / 2.0),
                ),
                mm,
            );
        }
        let rail = r.range(0.05, 0.1);
        let mm = again(mats, &seat_mat);
        m.add(
            PartKind::Backrest,
            bx([bt / 2.0, w / 2.0, rail / 2.0]),
            pivoted(pivot, tilt, Vector3::new(0.0, 0.0, bh - rail / 2.0)),
            mm,
        );
        let n = r.int_inclusive(2, 4);
        let inner = w - 2.0 * pw;
        let sw = r.range(0.015, 0.03);
        let slat_h = bh - rail;
        for k in 0..n {
            let y = -inner / 2.0 + inner * (k as f64 + 1.0) / (n as f64 + 1.0);
            let mm = again(mats, &seat_mat);
            m.add(
                PartKind::Backrest,
                bx([bt / 3.0, sw / 2.0, slat_h / 2.0]),
                pivoted(pivot, tilt, Vector3::new(0.0, y, slat_h / 2.0)),
                mm,
            );
        }
    }
    if r.chance(0.3) {
        let ah = r.range(0.18, 0.25);
        let aw = r.range(0.04, 0.07);
        for s in [-1.0, 1.0] {
            let y = s * (w / 2.0 + aw / 2.0);
            let mm = again(mats, &seat_mat);
            m.add_span(
                PartKind::Armrest,
                [-d / 2.0, y - aw / 2.0, h + ah - 0.03],
                [d / 2.0 - 0.02, y + aw / 2.0, h + ah],
                mm,
            );
            let mm = again(mats, &leg_mat);
            m.add_span(
                PartKind::Armrest,
                [d / 2.0 - 0.06, y - 0.015, h - t],
                [d / 2.0 - 0.03, y + 0.015, h + ah - 0.03],
                mm,
            );
        }
    }
    m.centered()
}

/// Sofa: base and back frame, 2-3 seat and back cushions, two armrests, four legs.
pub(crate) fn sofa(r: &mut SimRng, mats: &mut Mats, seats: usize) -> Model {
    let mut m = Model::new(Category::Sofa);
    let n = seats.clamp(2, 3);
    let sw = r.range(0.5, 0.68);
    let aw = r.range(0.1, 0.24);
    let inner = n as f64 * sw;
    let half_w = inner / 2.0 + aw;
    let d = r.range(0.8, 0.98);
    let lh = r.range(0.04, 0.12);
    let base_top = lh + r.range(0.18, 0.28);
    let back_top = r.range(0.75, 0.95);
    let arm_top = r.range(0.55, 0.7);
    let bd = r.range(0.14, 0.24);
    let up = if r.chance(0.6) {
        mats.make(Texture::Fabric, palette::fabric(r))
    } else {
        mats.make(Texture::Leather, palette::leather(r))
    };
    let legm = if r.chance(0.5) {
        mats.make(Texture::Wood, palette::wood(r))
    } else {
        mats.make(Texture::Metal, palette::metal(r))
    };
    let mm = again(mats, &up);
    m.add_span(
        PartKind::SofaBase,
        [-d / 2.0, -inner / 2.0, lh],
        [d / 2.0, inner / 2.0, base_top],
        mm,
    );
    let mm = again(mats, &up);
    m.add_span(
        PartKind::SofaBase,
        [-d / 2.0, -inner / 2.0, base_top],
        [-d / 2.0 + bd, inner / 2.0, back_top],
        mm,
    );
    for s in [-1.0, 1.0] {
        let mm = again(mats, &up);
        let y0 = s * inner / 2.0;
        let y1 = s * half_w;
        m.add_span(
            PartKind::Armrest,
            [-d / 2.0, y0, lh],
            [d / 2.0, y1, arm_top],
            mm,
        );
    }
    let ct = r.range(0.1, 0.17);
    let bct = r.range(0.12, 0.2);
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -r.range(0.05, 0.2));
    let back_h = back_top - base_top - ct + r.range(-0.02, 0.06);
    for k in 0..n {
        let y0 = -inner / 2.0 + k as f64 * sw + 0.005;
        let y1 = y0 + sw - 0.01;
        let mm = again(mats, &up);
        m.add_span(
            PartKind::SeatCushion,
            [-d / 2.0 + bd + bct * 0.6, y0, base_top],
            [d / 2.0 - 0.01, y1, base_top + ct],
            mm,
        );
        let mm = again(mats, &up);
        let pivot = Vector3::new(
            -d / 2.0 + bd + bct / 2.0 + 0.01,
            0.5 * (y0 + y1),
            base_top + ct,
        );
        m.add(
            PartKind::BackCushion,
            bx([bct / 2.0, (y1 - y0) / 2.0, back_h / 2.0]),
            pivoted(pivot, tilt, Vector3::new(0.0, 0.0, back_h / 2.0)),
            mm,
        );
    }
    let lt = r.range(0.03, 0.06);
    for (x, y) in corners(d, 2.0 * half_w, lt / 2.0 + 0.03) {
        let mm = again(mats, &legm);
        m.add_post(PartKind::Leg, x, y, 0.0, lh, lt / 2.0 * 0.8, lt / 2.0, mm);
    }
    m.centered()
}

/// Bed: frame, mattress, headboard (at local -X, against the wall), optional footboard,
/// 1-2 ellipsoid pillows, optional blanket. The front (+X) is the foot end.
pub(crate) fn bed(r: &mut SimRng, mats: &mut Mats, width: f64) -> Model {
    let mut m = Model::new(Category::Bed);
    let bw = width;
    let bl = r.range(1.9, 2.1);
    let margin = r.range(0.02, 0.08);
    let frame_top = r.range(0.25, 0.45);
    let hb_t = r.range(0.04, 0.1);
    let frame = if r.chance(0.6) {
        mats.make(Texture::Wood, palette::wood(r))
    } else {
        mats.make(Texture::Fabric, palette::fabric(r))
    };
    let fw = bw / 2.0 + margin;
    let x0 = -bl / 2.0 - margin;
    let x1 = bl / 2.0 + margin;
    let legs = r.chance(0.5);
    let frame_bottom = if legs { r.range(0.08, 0.15) } else { 0.0 };
    let mm = again(mats, &frame);
    m.add_span(
        PartKind::BedFrame,
        [x0, -fw, frame_bottom],
        [x1, fw, frame_top],
        mm,
    );
    if legs {
        add_legs(
            &mut m,
            r,
            x1 - x0,
            2.0 * fw,
            frame_bottom,
            0.05,
            frame,
            mats,
        );
    }
    let mt = r.range(0.18, 0.28);
    let mattress = mats.make(Texture::Fabric, palette::bedding(r));
    let top = frame_top + mt;
    m.add_span(
        PartKind::Mattress,
        [-bl / 2.0, -bw / 2.0, frame_top],
        [bl / 2.0, bw / 2.0, top],
        mattress,
    );
    let hb_top = r.range(0.9, 1.3);
    let mm = again(mats, &frame);
    m.add_span(
        PartKind::Headboard,
        [x0 - hb_t, -fw, 0.0],
        [x0, fw, hb_top],
        mm,
    );
    if r.chance(0.4) {
        let fb_top = (top + r.range(-0.1, 0.15)).max(frame_top + 0.1);
        let mm = again(mats, &frame);
        m.add_span(
            PartKind::Footboard,
            [x1, -fw, 0.0],
            [x1 + hb_t, fw, fb_top],
            mm,
        );
    }
    let bedding = palette::bedding(r);
    let pillows = if bw < 1.5 && r.chance(0.5) { 1 } else { 2 };
    let pr = [
        r.range(0.17, 0.24),
        r.range(0.26, 0.36),
        r.range(0.05, 0.09),
    ];
    for k in 0..pillows {
        let y = if pillows == 1 {
            0.0
        } else {
            (if k == 0 { -1.0 } else { 1.0 }) * bw / 4.0
        };
        let pr1 = [pr[0], pr[1].min(bw / 4.0 - 0.01).max(0.15), pr[2]];
        let pm = mats.make(Texture::Fabric, bedding);
        m.add(
            PartKind::Pillow,
            ell(pr1),
            at(-bl / 2.0 + pr1[0] + 0.05, y, top + pr1[2] * 0.7),
            pm,
        );
    }
    if r.chance(0.7) {
        let frac = r.range(0.55, 0.75);
        let bm = mats.make(Texture::Fabric, palette::fabric(r));
        m.add_span(
            PartKind::Blanket,
            [
                bl / 2.0 - frac * bl,
                -bw / 2.0 - 0.02,
                top - r.range(0.08, 0.15),
            ],
            [bl / 2.0 + 0.02, bw / 2.0 + 0.02, top + 0.025],
            bm,
        );
    }
    m.centered()
}

/// Toilet: bowl, seat, lid (closed or raised), tank at the back (local -X).
pub(crate) fn toilet(r: &mut SimRng, mats: &mut Mats) -> Model {
    let mut m = Model::new(Category::Toilet);
    let ceramic = mats.make(Texture::Ceramic, palette::ceramic(r));
    let seat = if r.chance(0.7) {
        ceramic
    } else if r.chance(0.5) {
        mats.make(Texture::Plastic, palette::plastic(r))
    } else {
        mats.make(Texture::Wood, palette::wood(r))
    };
    let td = r.range(0.15, 0.22);
    let tw = r.range(0.36, 0.5);
    let tb = r.range(0.38, 0.45);
    let tt = tb + r.range(0.28, 0.4);
    let bl = r.range(0.45, 0.55);
    let bw = r.range(0.34, 0.4);
    let bh = r.range(0.38, 0.42);
    let mm = again(mats, &ceramic);
    m.add_span(PartKind::Tank, [0.0, -tw / 2.0, tb], [td, tw / 2.0, tt], mm);
    let bx_c = td + bl / 2.0 - 0.06;
    let mm = again(mats, &ceramic);
    if r.chance(0.5) {
        m.add(
            PartKind::Bowl,
            ell([bl / 2.0, bw / 2.0, bh / 2.0]),
            at(bx_c, 0.0, bh / 2.0),
            mm,
        );
    } else {
        let rt = bw / 2.0;
        m.add_post(
            PartKind::Bowl,
            bx_c,
            0.0,
            0.0,
            bh,
            rt * r.range(0.6, 0.8),
            rt,
            mm,
        );
    }
    // Pedestal linking bowl and tank so the toilet reads as one object.
    let mm = again(mats, &ceramic);
    m.add_span(
        PartKind::Bowl,
        [0.02, -bw / 4.0, 0.0],
        [bx_c, bw / 4.0, bh * 0.9],
        mm,
    );
    let st = 0.025;
    let sm = again(mats, &seat);
    m.add(
        PartKind::ToiletSeat,
        ell([bl / 2.0, bw / 2.0, st / 2.0]),
        at(bx_c + 0.01, 0.0, bh + st / 2.0),
        sm,
    );
    let lm = again(mats, &seat);
    if r.chance(0.6) {
        m.add(
            PartKind::Lid,
            ell([bl / 2.0 - 0.01, bw / 2.0 - 0.01, 0.012]),
            at(bx_c + 0.01, 0.0, bh + st + 0.012),
            lm,
        );
    } else {
        m.add_span(
            PartKind::Lid,
            [td + 0.005, -bw / 2.0 + 0.02, bh + st],
            [td + 0.03, bw / 2.0 - 0.02, bh + st + bl - 0.04],
            lm,
        );
    }
    m.centered()
}

/// TV or monitor: bezel, a thin screen on its front face, and a stand, standing on `base_z`
/// with the screen centre at `center_z`.
pub(crate) fn tv_monitor(
    r: &mut SimRng,
    mats: &mut Mats,
    screen_w: f64,
    base_z: f64,
    center_z: f64,
) -> Model {
    let mut m = Model::new(Category::TvMonitor);
    let sh = screen_w * r.range(0.52, 0.6);
    let bd = r.range(0.025, 0.07);
    let margin = r.range(0.008, 0.03);
    let body = if r.chance(0.7) {
        mats.make(Texture::Plastic, palette::shade(palette::plastic(r), 0.4))
    } else {
        mats.make(Texture::Metal, palette::metal(r))
    };
    let center_z = center_z.max(base_z + sh / 2.0 + margin + 0.05);
    let mm = again(mats, &body);
    m.add_span(
        PartKind::Bezel,
        [
            -bd / 2.0,
            -screen_w / 2.0 - margin,
            center_z - sh / 2.0 - margin,
        ],
        [
            bd / 2.0,
            screen_w / 2.0 + margin,
            center_z + sh / 2.0 + margin,
        ],
        mm,
    );
    let sc = mats.make(Texture::Screen, palette::screen(r));
    m.add_span(
        PartKind::Screen,
        [bd / 2.0, -screen_w / 2.0, center_z - sh / 2.0],
        [bd / 2.0 + 0.006, screen_w / 2.0, center_z + sh / 2.0],
        sc,
    );
    let bottom = center_z - sh / 2.0 - margin;
    let foot_d = r.range(0.12, 0.22).max(bd + 0.04);
    if r.chance(0.6) {
        let neck_w = r.range(0.04, 0.1);
        let mm = again(mats, &body);
        m.add_span(
            PartKind::Stand,
            [-bd / 2.0 - 0.03, -neck_w / 2.0, base_z + 0.015],
            [-bd / 2.0, neck_w / 2.0, bottom + sh * 0.3],
            mm,
        );
        let plate_w = r.range(0.15, 0.3).min(screen_w * 0.8);
        let mm = again(mats, &body);
        m.add_span(
            PartKind::Stand,
            [-foot_d / 2.0 - 0.02, -plate_w / 2.0, base_z],
            [foot_d / 2.0 - 0.02, plate_w / 2.0, base_z + 0.015],
            mm,
        );
    } else {
        for s in [-1.0, 1.0] {
            let y = s * screen_w * r.range(0.3, 0.42);
            let mm = again(mats, &body);
            m.add_span(
                PartKind::Stand,
                [-foot_d / 2.0, y - 0.02, base_z],
                [foot_d / 2.0, y + 0.02, bottom + 0.01],
                mm,
            );
        }
    }
    m.centered()
}

/// Plant: tapered pot, soil, stem and tilted ellipsoid leaves; the pot stands on `base_z`.
/// `scale` 1 is a floor plant (0.5-1.5 m), smaller values give table plants.
pub(crate) fn plant(r: &mut SimRng, mats: &mut Mats, scale: f64, base_z: f64) -> Model {
    let mut m = Model::new(Category::Plant);
    let pr = r.range(0.1, 0.22) * scale.max(0.4);
    let ph = r.range(0.15, 0.4) * scale.max(0.4);
    let potm = if r.chance(0.5) {
        mats.make(Texture::Ceramic, palette::pot(r))
    } else {
        mats.make(Texture::Plastic, palette::pot(r))
    };
    m.add_post(
        PartKind::Pot,
        0.0,
        0.0,
        base_z,
        ph,
        pr * r.range(0.65, 0.85),
        pr,
        potm,
    );
    let soil = mats.make(Texture::Soil, palette::soil(r));
    m.add_post(
        PartKind::Soil,
        0.0,
        0.0,
        base_z + ph - 0.03,
        0.02,
        pr * 0.9,
        pr * 0.92,
        soil,
    );
    let stem_h = r.range(0.3, 1.1) * scale;
    let stem_c = palette::hsv(r.range(30.0, 100.0), r.range(0.3, 0.6), r.range(0.2, 0.5));
    let stem = mats.make(Texture::Wood, stem_c);
    let sr = r.range(0.008, 0.025);
    m.add_post(
        PartKind::Stem,
        0.0,
        0.0,
        base_z + ph - 0.02,
        stem_h,
        sr,
        sr * 0.7,
        stem,
    );
    let leaf_c = palette::leaf(r);
    let n = r.int_inclusive(4, 7);
    let bushy = r.chance(0.35);
    let top = base_z + ph + stem_h;
    for k in 0..n {
        let yaw = std::f64::consts::TAU * (k as f64 + r.range(0.0, 0.6)) / n as f64;
        let lm = mats.make(Texture::Leaf, leaf_c);
        if bushy {
            let rad = [
                r.range(0.1, 0.22) * scale,
                r.range(0.08, 0.18) * scale,
                r.range(0.08, 0.16) * scale,
            ];
            let off = r.range(0.03, 0.12) * scale;
            let z = top - r.range(0.0, 0.25) * stem_h;
            m.add(
                PartKind::Leaves,
                ell(rad),
                Isometry3::from_parts(
                    Translation3::new(off * yaw.cos(), off * yaw.sin(), z),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
                ),
                lm,
            );
        } else {
            let len = r.range(0.1, 0.28) * scale.max(0.5);
            let wid = len * r.range(0.2, 0.45);
            let tilt = r.range(-0.2, 0.8);
            let z = base_z + ph + stem_h * r.range(0.45, 1.0);
            let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
                * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -tilt);
            // The leaf's base touches the stem; its centre sits half a length outwards.
            let off = rot * Vector3::new(len * 0.95, 0.0, 0.0);
            m.add(
                PartKind::Leaves,
                ell([len, wid, 0.012]),
                Isometry3::from_parts(Translation3::new(off.x, off.y, z + off.z), rot),
                lm,
            );
        }
    }
    m.centered()
}

/// Table: tabletop (rectangular or round) on four legs or a pedestal.
pub(crate) fn table(r: &mut SimRng, mats: &mut Mats, d: f64, w: f64, height: f64) -> Model {
    let mut m = Model::new(Category::Table);
    let top = if r.chance(0.7) {
        mats.make(Texture::Wood, palette::wood(r))
    } else if r.chance(0.5) {
        mats.make(Texture::Plastic, palette::plastic(r))
    } else {
        mats.make(Texture::Ceramic, palette::tile(r))
    };
    let legm = if r.chance(0.6) {
        again(mats, &top)
    } else {
        mats.make(Texture::Metal, palette::metal(r))
    };
    let tt = r.range(0.025, 0.05);
    let round = (d - w).abs() < 0.15 && r.chance(0.5);
    if round {
        let rad = 0.5 * d.min(w);
        m.add_post(PartKind::Tabletop, 0.0, 0.0, height - tt, tt, rad, rad, top);
        let pr = r.range(0.03, 0.06);
        m.add_post(PartKind::Leg, 0.0, 0.0, 0.0, height - tt, pr, pr, legm);
        let mm = again(mats, &legm);
        m.add_post(PartKind::Leg, 0.0, 0.0, 0.0, 0.03, rad * 0.5, rad * 0.5, mm);
    } else {
        m.add_span(
            PartKind::Tabletop,
            [-d / 2.0, -w / 2.0, height - tt],
            [d / 2.0, w / 2.0, height],
            top,
        );
        let inset = r.range(0.0, 0.08);
        let lt = r.range(0.035, 0.07);
        add_legs(
            &mut m,
            r,
            d - 2.0 * inset,
            w - 2.0 * inset,
            height - tt,
            lt,
            legm,
            mats,
        );
    }
    m.centered()
}

/// Desk: tabletop on legs or side panels, optional drawer unit.
pub(crate) fn desk(r: &mut SimRng, mats: &mut Mats) -> Model {
    let mut m = Model::new(Category::Desk);
    let d = r.range(0.55, 0.75);
    let w = r.range(1.0, 1.6);
    let h = r.range(0.72, 0.76);
    let tt = r.range(0.025, 0.04);
    let top = if r.chance(0.6) {
        mats.make(Texture::Wood, palette::wood(r))
    } else {
        mats.make(Texture::Plastic, palette::plastic(r))
    };
    m.add_span(
        PartKind::Tabletop,
        [-d / 2.0, -w / 2.0, h - tt],
        [d / 2.0, w / 2.0, h],
        top,
    );
    if r.chance(0.5) {
        let legm = mats.make(Texture::Metal, palette::metal(r));
        let lt = r.range(0.03, 0.05);
        add_legs(&mut m, r, d, w, h - tt, lt, legm, mats);
    } else {
        for s in [-1.0, 1.0] {
            let mm = again(mats, &top);
            m.add_span(
                PartKind::SidePanel,
                [-d / 2.0, s * w / 2.0 - s * 0.025, 0.0],
                [d / 2.0, s * w / 2.0, h - tt],
                mm,
            );
        }
    }
    if r.chance(0.5) {
        let uw = r.range(0.3, 0.42).min(w * 0.35);
        let s = if r.chance(0.5) { 1.0 } else { -1.0 };
        let y0 = s * (w / 2.0 - 0.03);
        let y1 = y0 - s * uw;
        let mm = again(mats, &top);
        m.add_span(
            PartKind::Body,
            [-d / 2.0 + 0.03, y0, 0.05],
            [d / 2.0 - 0.03, y1, h - tt],
            mm,
        );
        let n = r.int_inclusive(2, 3);
        let dh = (h - tt - 0.07) / n as f64;
        let hm = mats.make(Texture::Metal, palette::metal(r));
        for k in 0..n {
            let z0 = 0.06 + k as f64 * dh;
            let mm = again(mats, &top);
            m.add_span(
                PartKind::Drawer,
                [d / 2.0 - 0.03, y0 - s * 0.01, z0],
                [d / 2.0 - 0.01, y1 + s * 0.01, z0 + dh - 0.01],
                mm,
            );
            let yc = 0.5 * (y0 + y1);
            let hh = again(mats, &hm);
            m.add_span(
                PartKind::Handle,
                [d / 2.0 - 0.01, yc - 0.05, z0 + dh / 2.0 - 0.01],
                [d / 2.0 + 0.01, yc + 0.05, z0 + dh / 2.0 + 0.01],
                hh,
            );
        }
    }
    m.centered()
}

/// Front style of case furniture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Front {
    Doors(usize),
    Drawers(usize),
}

/// Case furniture (cabinet, nightstand, wardrobe, TV stand, counter, refrigerator): a body with
/// doors or drawers on its front face and a handle on each.
#[allow(clippy::too_many_arguments)]
fn case(
    m: &mut Model,
    r: &mut SimRng,
    mats: &mut Mats,
    d: f64,
    w: f64,
    z0: f64,
    h: f64,
    front: Front,
    body: Material,
    handle: Material,
) {
    let mm = again(mats, &body);
    m.add_span(
        PartKind::Body,
        [-d / 2.0, -w / 2.0, z0],
        [d / 2.0, w / 2.0, z0 + h],
        mm,
    );
    let gap = 0.005;
    let ft = 0.018;
    let hl = r.range(0.06, 0.18);
    let vertical_handles = r.chance(0.5);
    match front {
        Front::Doors(n) => {
            let n = n.max(1);
            let dw = w / n as f64;
            for k in 0..n {
                let y0 = -w / 2.0 + k as f64 * dw + gap;
                let y1 = y0 + dw - 2.0 * gap;
                let mm = again(mats, &body);
                m.add_span(
                    PartKind::Door,
                    [d / 2.0, y0, z0 + gap],
                    [d / 2.0 + ft, y1, z0 + h - gap],
                    mm,
                );
                // Handles near the meeting edge of paired doors, else near the free edge.
                let hy = if n == 1 {
                    y1 - 0.05
                } else if k % 2 == 0 {
                    y1 - 0.04
                } else {
                    y0 + 0.04
                };
                let hz = z0 + h * if h > 1.2 { 0.5 } else { 0.8 };
                let hm = again(mats, &handle);
                let a = if vertical_handles {
                    [0.006, 0.01, hl / 2.0]
                } else {
                    [0.006, hl / 2.0, 0.01]
                };
                m.add(PartKind::Handle, bx(a), at(d / 2.0 + ft + a[0], hy, hz), hm);
            }
        }
        Front::Drawers(n) => {
            let n = n.max(1);
            let dh = h / n as f64;
            for k in 0..n {
                let za = z0 + k as f64 * dh + gap;
                let zb = za + dh - 2.0 * gap;
                let mm = again(mats, &body);
                m.add_span(
                    PartKind::Drawer,
                    [d / 2.0, -w / 2.0 + gap, za],
                    [d / 2.0 + ft, w / 2.0 - gap, zb],
                    mm,
                );
                let hm = again(mats, &handle);
                m.add_span(
                    PartKind::Handle,
                    [d / 2.0 + ft, -hl / 2.0, 0.5 * (za + zb) - 0.01],
                    [d / 2.0 + ft + 0.012, hl / 2.0, 0.5 * (za + zb) + 0.01],
                    hm,
                );
            }
        }
    }
}

fn case_body_material(r: &mut SimRng, mats: &mut Mats) -> Material {
    match r.below(3) {
        0 | 1 => mats.make(Texture::Wood, palette::wood(r)),
        _ => mats.make(Texture::Plastic, palette::plastic(r)),
    }
}

/// Cabinet, nightstand, wardrobe or TV stand.
pub(crate) fn cabinet_like(r: &mut SimRng, mats: &mut Mats, category: Category) -> Model {
    let mut m = Model::new(category);
    let (d, w, h, front) = match category {
        Category::Nightstand => (
            r.range(0.35, 0.45),
            r.range(0.4, 0.55),
            r.range(0.45, 0.6),
            Front::Drawers(r.int_inclusive(1, 3) as usize),
        ),
        Category::Wardrobe => {
            let w = r.range(0.8, 1.6);
            (
                r.range(0.55, 0.65),
                w,
                r.range(1.8, 2.2),
                Front::Doors(if w > 1.1 { 2 } else { 1 + r.below(2) }),
            )
        }
        Category::TvStand => (
            r.range(0.35, 0.5),
            r.range(1.0, 1.8),
            r.range(0.4, 0.6),
            if r.chance(0.5) {
                Front::Doors(2)
            } else {
                Front::Drawers(r.int_inclusive(1, 2) as usize)
            },
        ),
        _ => (
            r.range(0.35, 0.5),
            r.range(0.5, 1.0),
            r.range(0.7, 1.1),
            if r.chance(0.6) {
                Front::Doors(1 + r.below(2))
            } else {
                Front::Drawers(r.int_inclusive(2, 4) as usize)
            },
        ),
    };
    let body = case_body_material(r, mats);
    let handle = mats.make(Texture::Metal, palette::metal(r));
    let legs = category != Category::Wardrobe && r.chance(0.35);
    let z0 = if legs { r.range(0.06, 0.15) } else { 0.0 };
    if legs {
        add_legs(&mut m, r, d, w, z0, 0.035, body, mats);
    }
    case(&mut m, r, mats, d, w, z0, h - z0, front, body, handle);
    m.centered()
}

/// Kitchen counter unit: body, doors or drawers, handles and a countertop.
pub(crate) fn counter(
    r: &mut SimRng,
    mats: &mut Mats,
    w: f64,
    body: Material,
    top: Material,
) -> Model {
    let mut m = Model::new(Category::Counter);
    let d = 0.58;
    let h = 0.86;
    let handle = mats.make(Texture::Metal, palette::metal(r));
    let front = if r.chance(0.6) {
        Front::Doors(if w > 0.7 { 2 } else { 1 })
    } else {
        Front::Drawers(r.int_inclusive(2, 4) as usize)
    };
    case(&mut m, r, mats, d, w, 0.08, h - 0.08, front, body, handle);
    let tm = again(mats, &top);
    m.add_span(
        PartKind::Countertop,
        [-d / 2.0 - 0.02, -w / 2.0, h],
        [d / 2.0 + 0.04, w / 2.0, h + 0.04],
        tm,
    );
    m.centered()
}

/// Kitchen sink: a counter unit with a metal basin and a faucet.
pub(crate) fn kitchen_sink(
    r: &mut SimRng,
    mats: &mut Mats,
    w: f64,
    body: Material,
    top: Material,
) -> Model {
    let mut m = counter(r, mats, w, body, top);
    m.category = Category::Sink;
    let (lo, hi) = m.aabb();
    let cx = 0.5 * (lo.x + hi.x);
    let z = hi.z;
    let bm = mats.make(Texture::Metal, palette::metal(r));
    m.add_span(
        PartKind::Basin,
        [cx - 0.2, -w / 2.0 + 0.1, z - 0.2],
        [cx + 0.18, w / 2.0 - 0.1, z + 0.005],
        bm,
    );
    faucet(&mut m, mats, &bm, lo.x + 0.08, z);
    m
}

fn faucet(m: &mut Model, mats: &mut Mats, mat: &Material, x: f64, z: f64) {
    let fm = again(mats, mat);
    m.add_post(PartKind::Faucet, x, 0.0, z, 0.22, 0.015, 0.015, fm);
    let fm = again(mats, mat);
    m.add_span(
        PartKind::Faucet,
        [x, -0.012, z + 0.2],
        [x + 0.14, 0.012, z + 0.225],
        fm,
    );
}

/// Bathroom sink: a vanity (or pedestal) with countertop, ceramic basin and faucet.
pub(crate) fn bathroom_sink(r: &mut SimRng, mats: &mut Mats) -> Model {
    let mut m = Model::new(Category::Sink);
    let d = r.range(0.4, 0.55);
    let w = r.range(0.5, 0.9);
    let h = r.range(0.8, 0.88);
    let ceramic = mats.make(Texture::Ceramic, palette::ceramic(r));
    let metal = mats.make(Texture::Metal, palette::metal(r));
    if r.chance(0.6) {
        let body = case_body_material(r, mats);
        case(
            &mut m,
            r,
            mats,
            d,
            w,
            0.0,
            h - 0.03,
            Front::Doors(if w > 0.65 { 2 } else { 1 }),
            body,
            metal,
        );
        let top = mats.make(Texture::Ceramic, palette::tile(r));
        m.add_span(
            PartKind::Countertop,
            [-d / 2.0, -w / 2.0, h - 0.03],
            [d / 2.0 + 0.03, w / 2.0, h],
            top,
        );
        m.add(
            PartKind::Basin,
            ell([d * 0.32, w * 0.3, 0.07]),
            at(0.03, 0.0, h + 0.02),
            ceramic,
        );
        faucet(&mut m, mats, &metal, -d / 2.0 + 0.06, h);
    } else {
        let cm = again(mats, &ceramic);
        m.add_post(PartKind::Body, -0.05, 0.0, 0.0, h - 0.12, 0.09, 0.07, cm);
        m.add_span(
            PartKind::Basin,
            [-d / 2.0, -w / 2.0, h - 0.15],
            [d / 2.0, w / 2.0, h],
            ceramic,
        );
        faucet(&mut m, mats, &metal, -d / 2.0 + 0.05, h);
    }
    m.centered()
}

/// Bathtub: bottom and four walls (a hollow tub) with a faucet at one end; its long axis is
/// local Y so its long side goes against a wall.
pub(crate) fn bathtub(r: &mut SimRng, mats: &mut Mats, length: f64) -> Model {
    let mut m = Model::new(Category::Bathtub);
    let w = r.range(0.7, 0.8);
    let l = length;
    let h = r.range(0.5, 0.6);
    let t = r.range(0.06, 0.1);
    let c = mats.make(Texture::Ceramic, palette::ceramic(r));
    let mut part = |m: &mut Model, lo: [f64; 3], hi: [f64; 3]| {
        let mm = again(mats, &c);
        m.add_span(PartKind::Tub, lo, hi, mm);
    };
    part(&mut m, [-w / 2.0, -l / 2.0, 0.0], [w / 2.0, l / 2.0, 0.12]);
    part(
        &mut m,
        [-w / 2.0, -l / 2.0, 0.12],
        [-w / 2.0 + t, l / 2.0, h],
    );
    part(&mut m, [w / 2.0 - t, -l / 2.0, 0.12], [w / 2.0, l / 2.0, h]);
    part(
        &mut m,
        [-w / 2.0 + t, -l / 2.0, 0.12],
        [w / 2.0 - t, -l / 2.0 + t, h],
    );
    part(
        &mut m,
        [-w / 2.0 + t, l / 2.0 - t, 0.12],
        [w / 2.0 - t, l / 2.0, h],
    );
    let metal = mats.make(Texture::Metal, palette::metal(r));
    let fm = again(mats, &metal);
    m.add_post(
        PartKind::Faucet,
        -w / 2.0 + t / 2.0,
        -l / 2.0 + t / 2.0 + 0.1,
        h,
        0.12,
        0.015,
        0.015,
        fm,
    );
    m.centered()
}

/// Shelf: two side panels, a back panel and 3-5 boards.
pub(crate) fn shelf(r: &mut SimRng, mats: &mut Mats) -> Model {
    let mut m = Model::new(Category::Shelf);
    let d = r.range(0.25, 0.4);
    let w = r.range(0.6, 1.2);
    let h = r.range(0.8, 2.0);
    let t = r.range(0.015, 0.03);
    let mat = case_body_material(r, mats);
    for s in [-1.0, 1.0] {
        let mm = again(mats, &mat);
        m.add_span(
            PartKind::SidePanel,
            [-d / 2.0, s * (w / 2.0 - t), 0.0],
            [d / 2.0, s * w / 2.0, h],
            mm,
        );
    }
    let mm = again(mats, &mat);
    m.add_span(
        PartKind::Body,
        [-d / 2.0, -w / 2.0 + t, 0.0],
        [-d / 2.0 + 0.01, w / 2.0 - t, h],
        mm,
    );
    let n = ((h / 0.38).round() as i64).clamp(3, 5);
    for k in 0..n {
        let z = 0.03 + (h - 0.03 - t) * k as f64 / (n - 1) as f64;
        let mm = again(mats, &mat);
        m.add_span(
            PartKind::ShelfBoard,
            [-d / 2.0 + 0.01, -w / 2.0 + t, z],
            [d / 2.0, w / 2.0 - t, z + t],
            mm,
        );
    }
    m.centered()
}

/// Lamp: base, pole and tapered shade, standing on `base_z`; `floor` lamps are 1.4-1.8 m.
pub(crate) fn lamp(r: &mut SimRng, mats: &mut Mats, floor: bool, base_z: f64) -> Model {
    let mut m = Model::new(Category::Lamp);
    let (h, br, sr) = if floor {
        (r.range(1.4, 1.8), r.range(0.12, 0.18), r.range(0.17, 0.25))
    } else {
        (r.range(0.35, 0.55), r.range(0.06, 0.09), r.range(0.1, 0.16))
    };
    let metal = if r.chance(0.6) {
        mats.make(Texture::Metal, palette::metal(r))
    } else {
        mats.make(Texture::Ceramic, palette::ceramic(r))
    };
    let bh = if floor { 0.03 } else { r.range(0.03, 0.12) };
    m.add_post(
        PartKind::LampBase,
        0.0,
        0.0,
        base_z,
        bh,
        br,
        br * r.range(0.7, 1.0),
        metal,
    );
    let sh = sr * r.range(0.9, 1.3);
    let pm = again(mats, &metal);
    m.add_post(
        PartKind::Pole,
        0.0,
        0.0,
        base_z + bh,
        h - bh - sh * 0.5,
        0.012,
        0.012,
        pm,
    );
    let shade = mats.make(Texture::Fabric, palette::bedding(r));
    m.add_post(
        PartKind::Shade,
        0.0,
        0.0,
        base_z + h - sh,
        sh,
        sr,
        sr * r.range(0.55, 0.85),
        shade,
    );
    m.centered()
}

/// Refrigerator: body with freezer and main doors and their handles.
pub(crate) fn refrigerator(r: &mut SimRng, mats: &mut Mats) -> Model {
    let mut m = Model::new(Category::Refrigerator);
    let d = r.range(0.6, 0.72);
    let w = r.range(0.58, 0.8);
    let h = r.range(1.6, 1.9);
    let body = if r.chance(0.6) {
        mats.make(Texture::Metal, palette::metal(r))
    } else {
        mats.make(Texture::Plastic, palette::plastic(r))
    };
    let handle = mats.make(Texture::Metal, palette::metal(r));
    let mm = again(mats, &body);
    m.add_span(
        PartKind::Body,
        [-d / 2.0, -w / 2.0, 0.0],
        [d / 2.0, w / 2.0, h],
        mm,
    );
    let split = h * r.range(0.3, 0.4);
    let freezer_top = r.chance(0.5);
    // Height of the split between the two doors.
    let lo_h = if freezer_top { h - split } else { split };
    for (z0, z1) in [(0.01, lo_h - 0.005), (lo_h + 0.005, h - 0.01)] {
        let mm = again(mats, &body);
        m.add_span(
            PartKind::Door,
            [d / 2.0, -w / 2.0 + 0.005, z0],
            [d / 2.0 + 0.03, w / 2.0 - 0.005, z1],
            mm,
        );
        let hl = ((z1 - z0) * 0.5).min(0.5);
        let zc = if z1 > h * 0.6 {
            z0 + (z1 - z0) * 0.3
        } else {
            z1 - hl / 2.0 - 0.05
        };
        let zc = zc.max(z0 + hl / 2.0);
        let hm = again(mats, &handle);
        m.add_span(
            PartKind::Handle,
            [d / 2.0 + 0.03, w / 2.0 - 0.07, zc - hl / 2.0],
            [d / 2.0 + 0.055, w / 2.0 - 0.05, zc + hl / 2.0],
            hm,
        );
    }
    m.centered()
}

/// Stove: body with oven door and handle, four burners on top.
pub(crate) fn stove(r: &mut SimRng, mats: &mut Mats) -> Model {
    let mut m = Model::new(Category::Stove);
    let d = 0.6;
    let w = r.range(0.58, 0.76);
    let h = 0.9;
    let body = if r.chance(0.6) {
        mats.make(Texture::Metal, palette::metal(r))
    } else {
        mats.make(Texture::Plastic, palette::plastic(r))
    };
    let handle = mats.make(Texture::Metal, palette::metal(r));
    let mm = again(mats, &body);
    m.add_span(
        PartKind::Body,
        [-d / 2.0, -w / 2.0, 0.0],
        [d / 2.0, w / 2.0, h],
        mm,
    );
    let dm = again(mats, &body);
    m.add_span(
        PartKind::Door,
        [d / 2.0, -w / 2.0 + 0.03, 0.1],
        [d / 2.0 + 0.02, w / 2.0 - 0.03, h - 0.2],
        dm,
    );
    let hm = again(mats, &handle);
    m.add_span(
        PartKind::Handle,
        [d / 2.0 + 0.02, -w / 2.0 + 0.08, h - 0.24],
        [d / 2.0 + 0.045, w / 2.0 - 0.08, h - 0.22],
        hm,
    );
    let bm = mats.make(Texture::Metal, palette::shade(palette::metal(r), 0.4));
    for (x, y) in corners(d * 0.55, w * 0.6, 0.0) {
        let rr = r.range(0.06, 0.1);
        let mm = again(mats, &bm);
        m.add_post(PartKind::Burner, x, y, h, 0.015, rr, rr, mm);
    }
    m.centered()
}

/// Rug: one thin box.
pub(crate) fn rug(r: &mut SimRng, mats: &mut Mats, d: f64, w: f64) -> Model {
    let mut m = Model::new(Category::Rug);
    let mm = mats.make(Texture::Carpet, palette::fabric(r));
    m.add_span(
        PartKind::RugSurface,
        [-d / 2.0, -w / 2.0, 0.0],
        [d / 2.0, w / 2.0, 0.012],
        mm,
    );
    m.centered()
}
