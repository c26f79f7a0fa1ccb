//! Deferred shading: procedural textures in each primitive's local frame, and a fixed light rig
//! (soft overhead key light, sky/ground hemisphere ambient, a weak camera headlight).
//!
//! Everything here is `f32` and allocation-free; it runs once per pixel.

use crate::scene::{Material, Primitive, Shape, Texture};

/// Per-primitive data the shading pass needs, precomputed once per scene.
#[derive(Clone, Debug)]
pub(super) struct PrimShade {
    /// Local-from-world rotation, row-major.
    pub rot_lw: [[f32; 3]; 3],
    /// Primitive origin in world coordinates.
    pub origin: [f32; 3],
    /// Shape kind and its parameters for analytic normals.
    pub shape: ShapeParams,
    /// Local bounding half extents.
    pub half: [f32; 3],
    /// Index of the longest local axis (wood grain, leaf veins).
    pub long_axis: usize,
    /// Pattern.
    pub texture: Texture,
    /// Main and accent colours, linear RGB.
    pub color: [f32; 3],
    pub accent: [f32; 3],
    /// Pattern size, metres (never below 1 mm).
    pub scale: f32,
    pub seed: u32,
    /// Label values.
    pub instance: u16,
    pub part: u16,
}

/// Shape parameters for analytic shading normals.
#[derive(Clone, Copy, Debug)]
pub(super) enum ShapeParams {
    Box,
    /// `slope` = −(r_top − r_bottom) / height, the z component of the unnormalised side normal.
    Cylinder {
        slope: f32,
    },
    /// `1 / radius²` per axis.
    Ellipsoid {
        inv_r2: [f32; 3],
    },
}

fn srgb_to_linear(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// Linear [0, 1] → sRGB byte, tabulated (4096 steps keep dark tones free of banding).
pub(super) struct SrgbLut(Box<[u8; 4096]>);

impl SrgbLut {
    pub(super) fn new() -> Self {
        let mut t = Box::new([0u8; 4096]);
        for (i, v) in t.iter_mut().enumerate() {
            *v = (linear_to_srgb(i as f32 / 4095.0) * 255.0 + 0.5) as u8;
        }
        Self(t)
    }

    #[inline]
    fn get(&self, c: f32) -> u8 {
        // Magic-number rounding instead of a saturating cast; NaN fails `>` and maps to 0.
        let c = if c > 0.0 { c.min(1.0) } else { 0.0 };
        let i = (c * 4095.0 + MAGIC).to_bits() & 0xFFF;
        self.0[i as usize]
    }
}

impl PrimShade {
    pub(super) fn new(p: &Primitive) -> Self {
        let r = p.pose.rotation.to_rotation_matrix();
        let m = r.matrix();
        // Local-from-world is the transpose of world-from-local.
        let rot_lw = [0, 1, 2].map(|i| [0, 1, 2].map(|j| m[(j, i)] as f32));
        let t = p.pose.translation.vector;
        let h = p.shape.local_half_extents();
        let half = [h.x as f32, h.y as f32, h.z as f32];
        let long_axis = if half[0] >= half[1] && half[0] >= half[2] {
            0
        } else if half[1] >= half[2] {
            1
        } else {
            2
        };
        let shape = match p.shape {
            Shape::Box { .. } => ShapeParams::Box,
            Shape::Cylinder {
                radius_bottom,
                radius_top,
                half_height,
            } => ShapeParams::Cylinder {
                slope: if half_height > 0.0 {
                    (-(radius_top - radius_bottom) / (2.0 * half_height)) as f32
                } else {
                    0.0
                },
            },
            Shape::Ellipsoid { radii } => ShapeParams::Ellipsoid {
                inv_r2: [radii.x, radii.y, radii.z].map(|r| (1.0 / (r * r).max(1e-12)) as f32),
            },
        };
        let Material {
            texture,
            color,
            accent,
            scale,
            seed,
        } = p.material;
        Self {
            rot_lw,
            origin: [t.x as f32, t.y as f32, t.z as f32],
            shape,
            half,
            long_axis,
            texture,
            color: color.map(srgb_to_linear),
            accent: accent.map(srgb_to_linear),
            scale: if scale.is_finite() {
                scale.max(1e-3)
            } else {
                0.1
            },
            seed,
            instance: p.instance.0,
            part: p.part.id(),
        }
    }

    /// World-from-local applied to a vector.
    #[inline]
    pub(super) fn to_world(&self, v: [f32; 3]) -> [f32; 3] {
        let r = &self.rot_lw;
        [
            r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
            r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
            r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
        ]
    }

    /// Local coordinates of a world point.
    #[inline]
    pub(super) fn to_local(&self, p: [f32; 3]) -> [f32; 3] {
        let d = [
            p[0] - self.origin[0],
            p[1] - self.origin[1],
            p[2] - self.origin[2],
        ];
        let r = &self.rot_lw;
        [
            r[0][0] * d[0] + r[0][1] * d[1] + r[0][2] * d[2],
            r[1][0] * d[0] + r[1][1] * d[1] + r[1][2] * d[2],
            r[2][0] * d[0] + r[2][1] * d[1] + r[2][2] * d[2],
        ]
    }

    /// Local-from-world applied to a vector.
    #[inline]
    pub(super) fn rot_to_local(&self, d: [f32; 3]) -> [f32; 3] {
        let r = &self.rot_lw;
        [
            r[0][0] * d[0] + r[0][1] * d[1] + r[0][2] * d[2],
            r[1][0] * d[0] + r[1][1] * d[1] + r[1][2] * d[2],
            r[2][0] * d[0] + r[2][1] * d[1] + r[2][2] * d[2],
        ]
    }

    /// Analytic outward normal (unnormalised) of the curved surface at local point `q`.
    #[inline]
    pub(super) fn smooth_normal(&self, q: [f32; 3], flat: [f32; 3]) -> [f32; 3] {
        match self.shape {
            ShapeParams::Box => flat,
            ShapeParams::Cylinder { slope } => {
                let rho = (q[0] * q[0] + q[1] * q[1]).sqrt().max(1e-6);
                [q[0] / rho, q[1] / rho, slope]
            }
            ShapeParams::Ellipsoid { inv_r2 } => {
                [q[0] * inv_r2[0], q[1] * inv_r2[1], q[2] * inv_r2[2]]
            }
        }
    }
}

const MAGIC: f32 = 12_582_912.0; // 1.5 · 2²³: adding it leaves round(x) in the low mantissa bits.

/// `floor(x)` as wrapping integer bits and as a float, without libm calls or Rust's saturating
/// float-to-int casts (both are slow on the baseline x86-64 target, and this runs several times
/// per pixel). Exact for |x| < 2²²; larger inputs give a meaningless value, never a panic.
#[inline]
fn floor_i(x: f32) -> (u32, f32) {
    let m = x + MAGIC;
    let r = m - MAGIC;
    let bits = m.to_bits().wrapping_sub(MAGIC.to_bits());
    // Branch-free: the rounding direction is data-dependent and would mispredict.
    let down = u32::from(r > x);
    (bits.wrapping_sub(down), r - down as f32)
}

/// `floor(x)` as a float (see [`floor_i`]).
#[inline]
fn ffloor(x: f32) -> f32 {
    floor_i(x).1
}

/// `floor(x)` as a wrapping integer (see [`floor_i`]).
#[inline]
fn ifloor(x: f32) -> i32 {
    floor_i(x).0 as i32
}

#[inline]
fn hash3(x: i32, y: i32, seed: u32) -> u32 {
    let mut h = (x as u32).wrapping_mul(0x8DA6_B343)
        ^ (y as u32).wrapping_mul(0xD816_3841)
        ^ seed.wrapping_mul(0xCB1A_B31F);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297A_2D39);
    h ^ (h >> 15)
}

/// Hash of a lattice cell in [0, 1).
#[inline]
fn cell(x: i32, y: i32, seed: u32) -> f32 {
    (hash3(x, y, seed) >> 8) as f32 * (1.0 / 16_777_216.0)
}

const fn table_hash(i: u32) -> u32 {
    let mut h = i.wrapping_mul(0x9E37_79B9) ^ 0x85EB_CA6B;
    h ^= h >> 16;
    h = h.wrapping_mul(0x7FEB_352D);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846C_A68B);
    h ^ (h >> 16)
}

const fn build_noise_table() -> [u8; 65536] {
    let mut t = [0u8; 65536];
    let mut i = 0;
    while i < 65536 {
        t[i] = (table_hash(i as u32) >> 24) as u8;
        i += 1;
    }
    t
}

/// Random lattice values for value noise, built at compile time. A table lookup is several
/// times cheaper than hashing four lattice corners per sample; each seed reads the table at
/// its own offset, and the 256-cell period is metres to tens of metres at the frequencies used.
static NOISE_TABLE: [u8; 65536] = build_noise_table();

/// `round(x · 256)` as a wrapping integer: 8 fractional bits of fixed point in two float
/// operations. Exact for |x| < 2¹⁴; larger inputs give a meaningless value, never a panic.
#[inline(always)]
fn fixed8(x: f32) -> i32 {
    (x * 256.0 + MAGIC).to_bits().wrapping_sub(MAGIC.to_bits()) as i32
}

const fn build_smooth_table() -> [i32; 256] {
    let mut t = [0i32; 256];
    let mut i = 0;
    while i < 256 {
        // smoothstep(i / 256) · 256, rounded; integer arithmetic keeps this a const fn.
        let x = i as i64;
        t[i] = ((x * x * (3 * 256 - 2 * x) + (1 << 15)) >> 16) as i32;
        i += 1;
    }
    t
}

/// Smoothstep of the 8-bit cell fraction, in 1/256 steps (sub-millimetre even for the
/// finest pattern).
static SMOOTH: [i32; 256] = build_smooth_table();

/// 2-D value noise in [0, 1] with smoothstep interpolation (cheap and good enough for mottling).
/// Interpolates in fixed point: no float floor, no per-corner int-to-float conversions.
#[inline(always)]
fn noise(x: f32, y: f32, seed: u32) -> f32 {
    let h = seed.wrapping_mul(0x9E37_79B9);
    let (xi, yi) = (fixed8(x), fixed8(y));
    let ix = ((xi >> 8) as u32).wrapping_add(h >> 24);
    let iy = ((yi >> 8) as u32).wrapping_add(h >> 16);
    let sx = SMOOTH[(xi & 255) as usize];
    let sy = SMOOTH[(yi & 255) as usize];
    let (c0, c1) = (ix & 255, ix.wrapping_add(1) & 255);
    let (r0, r1) = ((iy & 255) << 8, (iy.wrapping_add(1) & 255) << 8);
    let at = |k: u32| i32::from(NOISE_TABLE[(k & 0xFFFF) as usize]);
    let a = at(r0 | c0);
    let b = at(r0 | c1);
    let c = at(r1 | c0);
    let d = at(r1 | c1);
    let top = (a << 8) + (b - a) * sx;
    let bot = (c << 8) + (d - c) * sx;
    ((top << 8) + (bot - top) * sy) as f32 * (1.0 / (255.0 * 65536.0))
}

/// Two octaves of value noise.
#[inline]
fn fbm(x: f32, y: f32, seed: u32) -> f32 {
    0.65 * noise(x, y, seed) + 0.35 * noise(x * 2.03 + 7.1, y * 2.03 + 3.7, seed ^ 0x5bd1)
}

#[inline]
fn mix3(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

#[inline]
fn scale3(a: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[inline]
fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Triangle wave in [0, 1] with period 1 (0 at integers): a cheap `sin` stand-in for stripes.
#[inline]
fn tri_wave(x: f32) -> f32 {
    (x - ffloor(x) - 0.5).abs() * 2.0
}

/// How much of a pattern with period `period` metres survives at this pixel footprint: high
/// frequencies fade out instead of aliasing into shimmering noise.
#[inline]
fn lod(period: f32, footprint: f32) -> f32 {
    // Multiplying by 2 / period folds to one constant for the literal periods used.
    (2.0 - footprint * (2.0 / period)).clamp(0.0, 1.0)
}

/// Surface reflectance at a point: albedo (linear RGB), specular strength and sharpness.
pub(super) struct Surface {
    pub albedo: [f32; 3],
    pub spec: f32,
    /// Number of squarings of n·h (exponent 2^k).
    pub sharp: u8,
}

/// Box/triplanar mapping: the local axis closest to the normal, and the two in-plane axes
/// the texture is projected onto.
#[derive(Clone, Copy, Debug)]
pub(super) struct Axes {
    axis: usize,
    ia: usize,
    ib: usize,
}

impl Axes {
    /// Axes for local normal `n`.
    #[inline]
    pub(super) fn of(n: [f32; 3]) -> Axes {
        let (an, bn, cn) = (n[0].abs(), n[1].abs(), n[2].abs());
        if an >= bn && an >= cn {
            Axes {
                axis: 0,
                ia: 1,
                ib: 2,
            }
        } else if bn >= cn {
            Axes {
                axis: 1,
                ia: 0,
                ib: 2,
            }
        } else {
            Axes {
                axis: 2,
                ia: 0,
                ib: 1,
            }
        }
    }
}

impl Axes {
    /// The two in-plane local axes the texture is projected onto.
    #[inline]
    pub(super) fn plane(self) -> (usize, usize) {
        (self.ia, self.ib)
    }
}

/// Pattern seed of a primitive's faces projected along `axes`.
#[inline]
pub(super) fn face_seed(ps: &PrimShade, axes: Axes) -> u32 {
    ps.seed
        .wrapping_mul(0x9E37_79B9)
        .wrapping_add(axes.axis as u32)
}

/// Broad mottling of paint at in-plane coordinates `(s, t)`: smooth over tens of
/// centimetres, so a run may interpolate it between pixels a few apart.
#[inline(always)]
pub(super) fn paint_broad(s: f32, t: f32, seed: u32) -> f32 {
    noise(s * PAINT_BROAD_FREQ, t * PAINT_BROAD_FREQ, seed)
}

/// Noise cells per metre of [`paint_broad`].
pub(super) const PAINT_BROAD_FREQ: f32 = 2.2;

/// Painted plaster of colour `col`: the broad mottling `broad` (from [`paint_broad`]) plus a
/// fine plaster grain that fades out with the pixel footprint.
#[inline(always)]
pub(super) fn paint(
    col: [f32; 3],
    s: f32,
    t: f32,
    seed: u32,
    broad: f32,
    footprint: f32,
) -> Surface {
    let fine = noise(s * 40.0, t * 40.0, seed ^ 77) - 0.5;
    let f = 0.88 + 0.22 * broad + 0.06 * fine * lod(1.0 / 40.0, footprint);
    Surface {
        albedo: scale3(col, f),
        spec: 0.02,
        sharp: 2,
    }
}

/// Evaluates the primitive's texture at local point `q`, projected along `axes`.
/// `footprint` is the approximate pixel size in metres at this depth.
#[inline(always)]
/// `texture` is normally `ps.texture`; passing it separately lets a caller that matches on it
/// once per run get one specialised copy of its pixel loop per pattern.
pub(super) fn texture(
    ps: &PrimShade,
    texture: Texture,
    q: [f32; 3],
    axes: Axes,
    footprint: f32,
) -> Surface {
    let Axes { axis, ia, ib } = axes;
    let (s, t) = (q[ia], q[ib]);
    let seed = face_seed(ps, axes);
    let col = ps.color;
    let acc = ps.accent;
    let sc = ps.scale;
    let plain = |spec: f32, sharp: u8, amount: f32| Surface {
        albedo: scale3(col, 1.0 + amount * (noise(s * 9.0, t * 9.0, seed) - 0.5)),
        spec,
        sharp,
    };
    match texture {
        Texture::Plain => plain(0.03, 3, 0.08),
        Texture::Plastic => plain(0.12, 4, 0.05),
        Texture::Paint => paint(col, s, t, seed, paint_broad(s, t, seed), footprint),
        Texture::Wood => {
            // Grain runs along the longest axis; on the end grain the rings are circular.
            let la = ps.long_axis;
            let (along, across) = if la == axis {
                (0.0, (s * s + t * t).sqrt())
            } else if la == ia {
                (s, t)
            } else {
                (t, s)
            };
            let warp = 0.9 * noise(along * 1.3, across * 4.0, seed);
            let g = tri_wave(across / sc * 2.0 + warp);
            let ring = g * g * g;
            let fibre =
                (noise(along * 4.0, across * 180.0, seed ^ 13) - 0.5) * lod(1.0 / 180.0, footprint);
            let base = mix3(col, acc, 0.75 * ring);
            Surface {
                albedo: scale3(base, 1.0 + 0.25 * fibre),
                spec: 0.06,
                sharp: 3,
            }
        }
        Texture::Fabric => {
            let p = (sc * 0.05).max(0.002);
            let (us, ut) = (s / p, t / p);
            let over = (ifloor(us).wrapping_add(ifloor(ut)) & 1) == 0;
            let thread = if over { tri_wave(ut) } else { tri_wave(us) };
            let weave = (1.0 - thread) * lod(p, footprint);
            let mottle = fbm(s * 14.0, t * 14.0, seed);
            let base = mix3(col, acc, 0.35 * weave + 0.3 * mottle);
            Surface {
                albedo: scale3(base, 0.95 + 0.1 * fbm(s * 2.0, t * 2.0, seed ^ 3)),
                spec: 0.0,
                sharp: 1,
            }
        }
        Texture::Leather => {
            let c = noise(s * 22.0, t * 22.0, seed);
            let crease = 1.0 - smoothstep(0.0, 0.05, (c - 0.5).abs());
            let pores = (noise(s * 160.0, t * 160.0, seed ^ 5) - 0.5) * lod(1.0 / 160.0, footprint);
            let base = mix3(col, acc, 0.45 * crease * lod(1.0 / 22.0, footprint));
            Surface {
                albedo: scale3(
                    base,
                    0.92 + 0.12 * fbm(s * 3.0, t * 3.0, seed) + 0.1 * pores,
                ),
                spec: 0.12,
                sharp: 3,
            }
        }
        Texture::Tiles => {
            let (fs, ft) = (s / sc, t / sc);
            let (cs, ct) = (ffloor(fs), ffloor(ft));
            let edge = (fs - cs)
                .min(1.0 - (fs - cs))
                .min((ft - ct).min(1.0 - (ft - ct)));
            let aa = (footprint / sc).max(1e-4);
            let grout = 1.0 - smoothstep(0.03, 0.03 + aa, edge);
            let tint = 0.94 + 0.12 * cell(ifloor(fs), ifloor(ft), seed);
            let tile = scale3(col, tint * (0.97 + 0.06 * noise(s * 7.0, t * 7.0, seed)));
            Surface {
                albedo: mix3(tile, acc, grout),
                spec: 0.25 * (1.0 - grout),
                sharp: 5,
            }
        }
        Texture::Planks => {
            // Boards of width `scale` run along the longer of the two in-plane local axes.
            let (along, across) = if ps.half[ia] >= ps.half[ib] {
                (s, t)
            } else {
                (t, s)
            };
            let row = ffloor(across / sc);
            let len = 1.2_f32;
            let irow = ifloor(across / sc);
            let off = cell(irow, 17, seed) * len;
            let seg = ffloor((along + off) / len);
            let fa = (along + off) / len - seg;
            let fb = across / sc - row;
            let seam_b = (fb.min(1.0 - fb) * sc).max(0.0);
            let seam_a = (fa.min(1.0 - fa) * len).max(0.0);
            let aa = footprint.max(1e-4);
            let seam = 1.0 - smoothstep(0.0015, 0.0015 + aa, seam_b.min(seam_a));
            let tint = 0.85 + 0.3 * cell(irow, ifloor((along + off) / len), seed ^ 9);
            let warp = 0.7 * noise(along * 1.5, across * 6.0, seed);
            let g = tri_wave(across / sc * 3.0 + warp + row * 0.37);
            let grain = g * g * g;
            let board = scale3(mix3(col, acc, 0.55 * grain), tint);
            Surface {
                albedo: mix3(board, scale3(acc, 0.45), seam),
                spec: 0.08,
                sharp: 4,
            }
        }
        Texture::Carpet => {
            let p = 0.004_f32;
            let speck = (cell(ifloor(s / p), ifloor(t / p), seed) - 0.5) * lod(p, footprint);
            let mid = noise(s * 40.0, t * 40.0, seed ^ 21);
            let low = noise(s * 3.0, t * 3.0, seed ^ 22);
            let base = mix3(col, acc, (0.35 * mid + 0.4 * speck + 0.15).clamp(0.0, 1.0));
            Surface {
                albedo: scale3(base, 0.88 + 0.2 * low),
                spec: 0.0,
                sharp: 1,
            }
        }
        Texture::Ceramic => Surface {
            albedo: scale3(col, 0.97 + 0.05 * noise(s * 5.0, t * 5.0, seed)),
            spec: 0.35,
            sharp: 4,
        },
        Texture::Metal => {
            // Brushing along the longer in-plane axis.
            let (along, across) = if ps.half[ia] >= ps.half[ib] {
                (s, t)
            } else {
                (t, s)
            };
            let streak =
                (noise(along * 4.0, across * 500.0, seed) - 0.5) * lod(1.0 / 500.0, footprint);
            let broad = noise(along * 2.0, across * 30.0, seed ^ 4);
            Surface {
                albedo: scale3(col, 0.85 + 0.2 * broad + 0.3 * streak),
                spec: 0.5,
                sharp: 4,
            }
        }
        Texture::Screen => {
            // Dark glass with a faint vertical sheen.
            let h = ps.half[2].max(1e-3);
            let sheen = 0.02 * (0.5 + 0.5 * (q[2] / h).clamp(-1.0, 1.0));
            Surface {
                albedo: [col[0] + sheen, col[1] + sheen, col[2] + sheen * 1.3],
                spec: 0.6,
                sharp: 6,
            }
        }
        Texture::Leaf => {
            // Midrib along the longest axis, side veins slanting out from it.
            let la = ps.long_axis;
            let wa = if la == 0 {
                if ps.half[1] >= ps.half[2] { 1 } else { 2 }
            } else if la == 1 {
                if ps.half[0] >= ps.half[2] { 0 } else { 2 }
            } else if ps.half[0] >= ps.half[1] {
                0
            } else {
                1
            };
            let w = ps.half[wa].max(1e-3);
            let (a, b) = (q[la], q[wa].abs());
            let mid = 1.0 - smoothstep(0.02 * w, 0.06 * w + footprint, b);
            let spacing = (0.35 * w).max(0.004);
            let side = 1.0
                - smoothstep(
                    0.0,
                    0.08 + footprint / spacing,
                    tri_wave((a - 0.8 * b) / spacing),
                );
            let vein = mid.max(0.6 * side * lod(spacing, footprint));
            let base = scale3(col, 0.9 + 0.2 * noise(q[la] * 30.0, q[wa] * 30.0, seed));
            Surface {
                albedo: mix3(base, acc, 0.6 * vein),
                spec: 0.1,
                sharp: 3,
            }
        }
        Texture::Soil => {
            let clumps = fbm(s * 25.0, t * 25.0, seed);
            let p = 0.004_f32;
            let grit = (cell(ifloor(s / p), ifloor(t / p), seed ^ 8) - 0.5) * lod(p, footprint);
            Surface {
                albedo: scale3(mix3(col, acc, clumps), 0.85 + 0.3 * grit),
                spec: 0.0,
                sharp: 1,
            }
        }
    }
}

/// Key light direction (world, unit): overhead, tilted so vertical faces facing different
/// ways get different brightness.
const KEY: [f32; 3] = [0.338_3, 0.225_5, 0.913_6];
const KEY_POWER: f32 = 0.62;
const SKY: [f32; 3] = [0.40, 0.41, 0.43];
const GROUND: [f32; 3] = [0.31, 0.295, 0.28];
const HEADLIGHT: f32 = 0.22;

/// Ambient plus key-light diffuse per channel for world normal `n`.
#[inline(always)]
fn ambient_key(n: [f32; 3]) -> [f32; 3] {
    let ndl = (n[0] * KEY[0] + n[1] * KEY[1] + n[2] * KEY[2]).max(0.0);
    let hemi = 0.5 + 0.5 * n[2];
    [0, 1, 2].map(|c| GROUND[c] + (SKY[c] - GROUND[c]) * hemi + KEY_POWER * ndl)
}

/// Blinn–Phong highlight of the key light from `n·h` (h unnormalised) and `|h|²`, plus a
/// soft view-facing sheen.
#[inline(always)]
fn specular(surf: &Surface, nh: f32, hl2: f32, ndv: f32) -> f32 {
    if surf.sharp <= 2 && surf.spec > 0.0 {
        // Broad, faint highlights (paint): s⁴ = (n·h)⁴ / |h|⁴ exactly, and v⁴ for the sheen;
        // no square root and one division. `sharp` is a constant in the specialised loops.
        let nh = nh.max(0.0);
        let s2 = nh * nh / hl2.max(1e-12);
        let v = ndv.max(0.0);
        let v2 = v * v;
        surf.spec * (s2 * s2 + 0.3 * v2 * v2)
    } else if surf.spec > 0.0 {
        let s = nh.max(0.0) / hl2.max(1e-12).sqrt();
        // Schlick's rational stand-in for s^e: one division instead of a power.
        let e = f32::from(1u16 << surf.sharp);
        let v = ndv.max(0.0);
        surf.spec * (s / (e - e * s + s) + 0.3 * v / (8.0 - 8.0 * v + v))
    } else {
        0.0
    }
}

/// Combines the light terms into the sRGB pixel.
#[inline(always)]
fn finish(
    lut: &SrgbLut,
    surf: &Surface,
    amb_key: [f32; 3],
    head: f32,
    spec: f32,
    z: f32,
) -> [u8; 3] {
    // Gentle fall-off with distance, like light from ceiling fixtures in one room.
    let fall = 1.08 / (1.0 + 0.015 * z * z);
    // Written out: `array::map` here is not inlined and costs dozens of instructions a pixel.
    let a = &surf.albedo;
    [
        lut.get((a[0] * (amb_key[0] + head) + spec) * fall),
        lut.get((a[1] * (amb_key[1] + head) + spec) * fall),
        lut.get((a[2] * (amb_key[2] + head) + spec) * fall),
    ]
}

/// Lights a surface and writes the sRGB pixel.
/// `n` = unit world normal, `view` = unit direction from camera to the point, `z` = depth.
#[inline]
pub(super) fn light(lut: &SrgbLut, surf: &Surface, n: [f32; 3], view: [f32; 3], z: f32) -> [u8; 3] {
    let ndv = -(n[0] * view[0] + n[1] * view[1] + n[2] * view[2]);
    let head = HEADLIGHT * ndv.max(0.0);
    let h = [KEY[0] - view[0], KEY[1] - view[1], KEY[2] - view[2]];
    let hl2 = h[0] * h[0] + h[1] * h[1] + h[2] * h[2];
    let nh = n[0] * h[0] + n[1] * h[1] + n[2] * h[2];
    finish(
        lut,
        surf,
        ambient_key(n),
        head,
        specular(surf, nh, hl2, ndv),
        z,
    )
}

/// Lighting of a flat face along one pixel run: the ray is `d + dx·x` (not unit), so every
/// dot product with it is linear in x and its squared length quadratic; only the view
/// normalisation and the highlight stay per pixel.
pub(super) struct FlatLight {
    amb_key: [f32; 3],
    nk: f32,
    nd: [f32; 2],
    kd: [f32; 2],
    dd: [f32; 3],
}

#[inline(always)]
fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl FlatLight {
    /// Set-up for unit world normal `n` and the run's ray `d` at x = 0 with step `dx`.
    #[inline]
    pub(super) fn new(n: [f32; 3], d: [f32; 3], dx: [f32; 3]) -> FlatLight {
        FlatLight {
            amb_key: ambient_key(n),
            nk: dot(n, KEY),
            nd: [dot(n, d), dot(n, dx)],
            kd: [dot(KEY, d), dot(KEY, dx)],
            dd: [dot(d, d), 2.0 * dot(d, dx), dot(dx, dx)],
        }
    }

    /// The pixel `x` steps into the run, at depth `z`.
    #[inline(always)]
    pub(super) fn shade(&self, lut: &SrgbLut, surf: &Surface, x: f32, z: f32) -> [u8; 3] {
        let len2 = self.dd[0] + x * (self.dd[1] + x * self.dd[2]);
        let il = 1.0 / len2.max(1e-20).sqrt();
        let ndv = -(self.nd[0] + self.nd[1] * x) * il;
        let head = HEADLIGHT * ndv.max(0.0);
        // h = KEY − view with |KEY| = |view| = 1: |h|² = 2 − 2 KEY·view, n·h = n·KEY + ndv.
        let kv = (self.kd[0] + self.kd[1] * x) * il;
        let spec = specular(surf, self.nk + ndv, 2.0 - 2.0 * kv, ndv);
        finish(lut, surf, self.amb_key, head, spec, z)
    }
}

/// The view-independent part of [`light`] for baking a texture: ambient, key light and the
/// headlight at a typical `n·v` (no highlight), at a typical depth `z`.
pub(super) fn bake_light(lut: &SrgbLut, surf: &Surface, n: [f32; 3], ndv: f32, z: f32) -> [u8; 3] {
    finish(lut, surf, ambient_key(n), HEADLIGHT * ndv.max(0.0), 0.0, z)
}
