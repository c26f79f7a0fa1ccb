//! The scenes of the habitat MOVE_FORWARD parity test (`tests/it/habitat_step.rs`), shared with
//! `examples/habitat_step_scenes.rs`, which writes them for the C++ reference harness
//! (`scripts/habitat-step/`): the test and the harness must step on the same triangles.

use gamap::rng::SimRng;
use gamap::sim::house::generate_house;
use gamap::sim::render::BakeParams;
use gamap::sim::scene::mesh::{FlatMaterial, TriangleMesh};

/// The parity scenes, by name: two built-in houses baked to triangles (the exporter's
/// geometry), a cluttered room and two storeys joined by a ramp.
pub fn step_scenes() -> Vec<(&'static str, TriangleMesh)> {
    vec![
        ("house-1004", house(1004)),
        ("house-1017", house(1017)),
        ("cluttered-room", cluttered_room()),
        ("two-storeys", two_storeys()),
    ]
}

/// A built-in house as its exported render mesh (coarse texels: only the geometry matters).
fn house(seed: u64) -> TriangleMesh {
    let params = BakeParams {
        texel_m: 0.5,
        page_size: 64,
        ..BakeParams::default()
    };
    gamap::sim::render::bake_scene(&generate_house(seed).scene, "house", &params).render
}

/// A 12 × 9 m room, walls 2.5 m high, with 40 boxes a seeded stream scatters: tables, low
/// steps the agent can climb (0.1 m), pillars, some turned; the gaps between them are what a
/// random walk pushes into.
fn cluttered_room() -> TriangleMesh {
    let mut mesh = Boxes::default();
    mesh.push([6.0, 4.5, -0.05], [6.0, 4.5, 0.05], 0.0);
    for (c, h, a) in [
        ([6.0, -0.05], [6.0, 0.05], 0.0),
        ([6.0, 9.05], [6.0, 0.05], 0.0),
        ([-0.05, 4.5], [0.05, 4.5], 0.0),
        ([12.05, 4.5], [0.05, 4.5], 0.0),
    ] {
        mesh.push([c[0], c[1], 1.25], [h[0], h[1], 1.25], a);
    }
    let mut rng = SimRng::stream(7, "habitat-step/cluttered-room");
    for _ in 0..40 {
        let (x, y) = (rng.range(0.5, 11.5), rng.range(0.5, 8.5));
        let kind = rng.below(3);
        let (hx, hy, top) = match kind {
            0 => (rng.range(0.3, 0.8), rng.range(0.3, 0.6), 0.75),
            1 => (rng.range(0.2, 0.6), rng.range(0.2, 0.6), 0.1),
            _ => (rng.range(0.1, 0.25), rng.range(0.1, 0.25), 2.5),
        };
        let turn = if rng.chance(0.5) {
            rng.range(0.0, std::f64::consts::PI)
        } else {
            0.0
        };
        mesh.push([x, y, top / 2.0], [hx, hy, top / 2.0], turn);
    }
    mesh.into_mesh()
}

/// Two floors 1 m apart joined by a ramp, 2 m wide along +X: the lower floor x ∈ [0, 4] at
/// z = 0, the ramp x ∈ [4, 8] rising to z = 1 (14°, walkable), the upper floor x ∈ [8, 12].
/// The scene-file tests walk it as it is; the parity scene adds walls.
pub fn ramp_floors() -> TriangleMesh {
    let profile = [(0.0f32, 0.0f32), (4.0, 0.0), (8.0, 1.0), (12.0, 1.0)];
    let mut floors = Boxes::default();
    for (x, z) in profile {
        floors.positions.push([x, 0.0, z]);
        floors.positions.push([x, 2.0, z]);
    }
    for k in 0..3u32 {
        let (a, b, c, d) = (2 * k, 2 * k + 1, 2 * k + 2, 2 * k + 3);
        // Counter-clockwise seen from above: the faces look up.
        floors.triangles.push([a, c, d]);
        floors.triangles.push([a, d, b]);
    }
    floors.into_mesh()
}

/// [`ramp_floors`] with 1 m walls along both sides.
fn two_storeys() -> TriangleMesh {
    let floors = ramp_floors();
    let mut walls = Boxes {
        positions: floors.positions,
        triangles: floors.triangles,
    };
    walls.push([6.0, -0.05, 1.0], [6.0, 0.05, 1.0], 0.0);
    walls.push([6.0, 2.05, 1.0], [6.0, 0.05, 1.0], 0.0);
    walls.into_mesh()
}

/// Triangles of boxes, each face counter-clockwise seen from outside.
#[derive(Default)]
struct Boxes {
    positions: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
}

impl Boxes {
    /// A box centred at `c` with half-sizes `h`, turned by `yaw` about +Z.
    fn push(&mut self, c: [f64; 3], h: [f64; 3], yaw: f64) {
        let base = self.positions.len() as u32;
        let (s, co) = yaw.sin_cos();
        for k in 0..8 {
            let (dx, dy, dz) = (
                if k & 1 == 0 { -h[0] } else { h[0] },
                if k & 2 == 0 { -h[1] } else { h[1] },
                if k & 4 == 0 { -h[2] } else { h[2] },
            );
            self.positions.push([
                (c[0] + co * dx - s * dy) as f32,
                (c[1] + s * dx + co * dy) as f32,
                (c[2] + dz) as f32,
            ]);
        }
        // Corner k has bit 0 = +x, bit 1 = +y, bit 2 = +z.
        for [a, b, c, d] in [
            [4, 5, 7, 6], // top, up
            [0, 2, 3, 1], // bottom, down
            [0, 1, 5, 4], // -y
            [2, 6, 7, 3], // +y
            [0, 4, 6, 2], // -x
            [1, 3, 7, 5], // +x
        ] {
            self.triangles.push([base + a, base + b, base + c]);
            self.triangles.push([base + a, base + c, base + d]);
        }
    }

    fn into_mesh(self) -> TriangleMesh {
        let n = self.triangles.len();
        TriangleMesh {
            uvs: vec![[0.0, 0.0]; self.positions.len()],
            positions: self.positions,
            triangles: self.triangles,
            triangle_materials: vec![0; n],
            materials: vec![FlatMaterial::default()],
            textures: vec![],
        }
    }
}

/// The mesh as OBJ `v`/`f` lines in Recast's frame (Y up: world `(x, y, z)` is `(x, z, -y)`,
/// as `NavMesh::build` turns it), coordinates in Rust's shortest round-trip form, so the
/// harness reads back exactly the floats the navmesh build gets.
pub fn recast_obj(mesh: &TriangleMesh) -> String {
    let mut out = String::new();
    for p in &mesh.positions {
        out.push_str(&format!("v {} {} {}\n", p[0], p[2], -p[1]));
    }
    for t in &mesh.triangles {
        out.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
    }
    out
}
