use std::collections::{BTreeMap, BTreeSet};

use super::*;
use crate::nav::{NavMesh, NavMeshParams};
use crate::scene::{PartKind, Shape};

/// Coarse textures: the geometry (and so the navmesh) is the simulator's, baking is fast.
fn coarse() -> BakeParams {
    BakeParams {
        texel_m: 0.25,
        page_size: 1024,
        ..BakeParams::default()
    }
}

#[test]
fn the_same_seed_gives_the_same_house_and_seeds_differ() {
    let a = generate_storeyed_house(20_003);
    assert_eq!(a, generate_storeyed_house(20_003));
    assert_ne!(
        a.scene.primitives,
        generate_storeyed_house(20_004).scene.primitives
    );
    assert_eq!(a.scene_id(), "gamap/storeyed-20003");
    assert_eq!(storeyed_seed(&a.scene_id()), Some(20_003));
    assert_eq!(storeyed_seed("gamap/house-20003"), None);
}

#[test]
fn houses_have_hm3d_like_storeys_rooms_and_climbable_stairs() {
    let mut storeys = [0usize; 4];
    let mut rooms = Vec::new();
    for seed in 0..60u64 {
        let h = generate_storeyed_house(seed);
        let n = h.storeys.len();
        assert!((1..=3).contains(&n), "seed {seed}: {n} storeys");
        storeys[n] += 1;
        rooms.push(h.rooms.len());
        assert!(
            (6..=16).contains(&h.rooms.len()),
            "seed {seed}: {} rooms",
            h.rooms.len()
        );
        assert_eq!(
            h.stairs.len(),
            n - 1,
            "seed {seed}: one flight between storeys"
        );
        let storey_height = h.storeys.get(1).map(|s| s.floor_z);
        for s in &h.stairs {
            // habitat's navmesh climbs 0.2 m and walks slopes up to 45°.
            assert!(
                s.riser <= MAX_RISER + 1e-9 && MAX_RISER < 0.2,
                "seed {seed}: riser {}",
                s.riser
            );
            let slope = (s.riser / s.going).atan().to_degrees();
            assert!(slope < 45.0, "seed {seed}: slope {slope}°");
            assert!((s.riser * s.risers as f64 - storey_height.unwrap()).abs() < 1e-9);
            assert!((s.head.z - s.foot.z - storey_height.unwrap()).abs() < 1e-9);
            assert!(s.width >= 0.9, "seed {seed}: stairs {} m wide", s.width);
        }
        // Every step is a box whose top is a multiple of the riser above its storey's floor.
        for p in h
            .scene
            .primitives
            .iter()
            .filter(|p| p.part == PartKind::Step)
        {
            let (lo, hi) = p.world_aabb();
            let s = &h.stairs[h.storey_at(lo.z + 0.01)];
            let k = (hi.z - lo.z) / s.riser;
            assert!(
                (k - k.round()).abs() < 1e-6 && k.round() >= 1.0,
                "seed {seed}: step {k}"
            );
        }
        // Each storey's rooms are joined by doorways or open sides (one component each).
        for s in 0..n {
            let on: Vec<usize> = h
                .rooms
                .iter()
                .filter(|r| r.storey == s)
                .map(|r| r.index)
                .collect();
            let mut parent: BTreeMap<usize, usize> = on.iter().map(|&r| (r, r)).collect();
            fn root(p: &mut BTreeMap<usize, usize>, mut x: usize) -> usize {
                while p[&x] != x {
                    x = p[&x];
                }
                x
            }
            let touching = |a: &StoreyRoom, b: &StoreyRoom| {
                a.pieces.iter().any(|pa| {
                    b.pieces.iter().any(|pb| {
                        let gap = WALL_THICKNESS + 1e-6;
                        let ox = pa[0].x.max(pb[0].x) < pa[1].x.min(pb[1].x) - 1.0;
                        let oy = pa[0].y.max(pb[0].y) < pa[1].y.min(pb[1].y) - 1.0;
                        let ax = (pa[1].x - pb[0].x).abs() < gap || (pb[1].x - pa[0].x).abs() < gap;
                        let ay = (pa[1].y - pb[0].y).abs() < gap || (pb[1].y - pa[0].y).abs() < gap;
                        (ax && oy) || (ay && ox)
                    })
                })
            };
            for d in h.doorways.iter().filter(|d| d.storey == s) {
                let [a, b] = d.doorway.rooms;
                let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
                parent.insert(ra, rb);
            }
            // Rooms with no doorway between them are joined through an open side (no wall):
            // they must at least touch along a metre.
            let lonely: Vec<usize> = on
                .iter()
                .copied()
                .filter(|&r| {
                    !h.doorways
                        .iter()
                        .any(|d| d.storey == s && d.doorway.rooms.contains(&r))
                })
                .collect();
            for r in lonely {
                assert!(
                    on.iter()
                        .any(|&o| o != r && touching(&h.rooms[r], &h.rooms[o])),
                    "seed {seed}: room {r} has no doorway and touches no room"
                );
            }
        }
        // Goals where such rooms have them.
        for r in &h.rooms {
            let has = |c: Category| {
                h.objects()
                    .any(|i| i.room == Some(r.index) && i.category == c)
            };
            match r.kind {
                RoomKind::Bedroom => assert!(
                    has(Category::Bed),
                    "seed {seed}: bedroom {} without a bed",
                    r.index
                ),
                RoomKind::Bathroom => assert!(
                    has(Category::Toilet),
                    "seed {seed}: bathroom {} without a toilet",
                    r.index
                ),
                _ => {}
            }
        }
        assert!(
            h.objects().any(|i| i.category == Category::Box),
            "seed {seed}: no clutter"
        );
    }
    rooms.sort_unstable();
    // Median 2 storeys and about 10 rooms, as HM3D val's scenes.
    assert!(
        storeys[2] >= storeys[1] && storeys[2] >= storeys[3],
        "{storeys:?}"
    );
    assert!((9..=11).contains(&rooms[rooms.len() / 2]), "{rooms:?}");
    assert!(storeys[1] > 0 && storeys[3] > 0, "{storeys:?}");
}

#[test]
fn every_object_stands_in_its_room_and_clutter_overlaps_nothing() {
    for seed in [20_000u64, 20_001, 20_007] {
        let h = generate_storeyed_house(seed);
        let inside = |r: &StoreyRoom, p: Point2<f64>| {
            r.pieces.iter().any(|[a, b]| {
                p.x >= a.x - 1e-6 && p.x <= b.x + 1e-6 && p.y >= a.y - 1e-6 && p.y <= b.y + 1e-6
            })
        };
        for inst in h.objects().filter(|i| i.category != Category::Stairs) {
            let room = &h.rooms[inst.room.expect("furniture stands in a room")];
            assert!(
                inside(room, inst.position),
                "seed {seed}: {:?} outside room {}",
                inst.category,
                room.index
            );
            // It stands on its room's storey.
            let (lo, _) = h.scene.primitives_of(inst.id).map(|p| p.world_aabb()).fold(
                (
                    Point3::new(f64::MAX, f64::MAX, f64::MAX),
                    Point3::new(f64::MIN, f64::MIN, f64::MIN),
                ),
                |(a, b), (c, d)| (a.inf(&c), b.sup(&d)),
            );
            let floor = h.storeys[room.storey].floor_z;
            assert!(
                lo.z >= floor - 1e-6 && lo.z < floor + h.storeys[room.storey].ceiling_height,
                "seed {seed}: {:?} at {} on storey {}",
                inst.category,
                lo.z,
                room.storey
            );
        }
        // Boxes are axis-aligned up to a small yaw; their boxes do not cut into any other
        // object's parts (they stand on, beside or under them).
        let boxes: Vec<_> = h
            .objects()
            .filter(|i| i.category == Category::Box)
            .collect();
        assert!(!boxes.is_empty());
        for b in boxes {
            let p = h.scene.primitives_of(b.id).next().unwrap();
            let Shape::Box { half_extents } = p.shape else {
                panic!("a box")
            };
            let c = p.pose.translation.vector;
            let shrink = Vector3::new(half_extents.x, half_extents.y, half_extents.z) * 0.5;
            for other in h.scene.primitives.iter().filter(|o| {
                o.instance != b.id
                    && !h
                        .scene
                        .instance(o.instance)
                        .unwrap()
                        .category
                        .is_structure()
            }) {
                let (lo, hi) = other.world_aabb();
                let core_lo = c - shrink;
                let core_hi = c + shrink;
                let hit = core_lo.x < hi.x
                    && lo.x < core_hi.x
                    && core_lo.y < hi.y
                    && lo.y < core_hi.y
                    && core_lo.z < hi.z
                    && lo.z < core_hi.z;
                assert!(
                    !hit,
                    "seed {seed}: box {} cuts into {:?}",
                    b.id.0,
                    h.scene.instance(other.instance).unwrap().category
                );
            }
        }
    }
}

#[test]
fn stairs_join_every_storey_on_habitats_navmesh() {
    // One house of each storey count.
    let mut by_storeys: BTreeMap<usize, u64> = BTreeMap::new();
    for seed in 20_000..20_040u64 {
        by_storeys
            .entry(generate_storeyed_house(seed).storeys.len())
            .or_insert(seed);
    }
    assert_eq!(by_storeys.len(), 3, "{by_storeys:?}");
    for (&n, &seed) in &by_storeys {
        let h = generate_storeyed_house(seed);
        let mesh = h.mesh_scene(&coarse());
        let nav = NavMesh::build(&mesh.render, &NavMeshParams::default()).unwrap();
        let mut area: BTreeMap<usize, f64> = BTreeMap::new();
        let mut storeys: BTreeMap<usize, BTreeSet<usize>> = BTreeMap::new();
        for p in nav.polygons() {
            *area.entry(p.island).or_default() += p.area;
            storeys
                .entry(p.island)
                .or_default()
                .insert(h.storey_at(p.vertices[0].z));
        }
        // The house's interior island: where points on the ground floor's rooms project (the
        // roof and furniture tops are islands of their own, as a scan's tables are).
        let mut votes: BTreeMap<usize, usize> = BTreeMap::new();
        for r in h.rooms.iter().filter(|r| r.storey == 0) {
            for [a, b] in &r.pieces {
                let p = Point3::new((a.x + b.x) / 2.0, (a.y + b.y) / 2.0, 0.0);
                if let Some(i) = nav.island_at(&p).filter(|_| nav.is_navigable(&p)) {
                    *votes.entry(i).or_default() += 1;
                }
            }
        }
        let (&main, _) = votes.iter().max_by_key(|v| *v.1).unwrap();
        assert!(
            area[&main] > 0.3 * h.floor_area(),
            "seed {seed}: interior {} m²",
            area[&main]
        );
        assert_eq!(
            storeys[&main].len(),
            n,
            "seed {seed}: the main island spans {:?}",
            storeys[&main]
        );
        // Every room but a closet (whose small floor may be all boxes) can be walked into.
        for r in h.rooms.iter().filter(|r| r.kind != RoomKind::Closet) {
            let z = h.storeys[r.storey].floor_z;
            let reached = r.pieces.iter().any(|[a, b]| {
                let (nx, ny) = (((b.x - a.x) / 0.1) as usize, ((b.y - a.y) / 0.1) as usize);
                (0..nx * ny).any(|k| {
                    let p = Point3::new(
                        a.x + 0.1 * (k % nx) as f64 + 0.05,
                        a.y + 0.1 * (k / nx) as f64 + 0.05,
                        z,
                    );
                    nav.is_navigable(&p) && nav.island_at(&p) == Some(main)
                })
            });
            assert!(
                reached,
                "seed {seed}: room {} ({}) is off the main island",
                r.index, r.kind
            );
        }
        for s in &h.stairs {
            let (foot, head) = (nav.snap(&s.foot).unwrap(), nav.snap(&s.head).unwrap());
            assert_eq!(nav.island_at(&foot), Some(main));
            assert_eq!(nav.island_at(&head), Some(main));
            let d = nav.geodesic_distance(&s.foot, &[s.head]).unwrap();
            let run = (s.head.xy() - s.foot.xy()).norm();
            assert!(
                d >= run && d < run + 3.0,
                "seed {seed}: {d} m over the stairs, run {run}"
            );
        }
    }
}

#[test]
fn the_coarse_bake_has_the_simulators_geometry() {
    let h = generate_storeyed_house(20_002);
    let fine = h.mesh_scene(&BakeParams::default());
    let coarse = h.mesh_scene(&coarse());
    assert_eq!(fine.render.positions, coarse.render.positions);
    assert_eq!(fine.render.triangles, coarse.render.triangles);
    assert_eq!(fine.instances, coarse.instances);
    assert_eq!(fine.objects, coarse.objects);
}

#[test]
fn rect_minus_leaves_exactly_the_rest() {
    let r = Rect::new(0.0, 0.0, 4.0, 3.0);
    let hole = Rect::new(1.0, -1.0, 2.5, 1.0);
    let pieces = rect_minus(&r, &hole);
    let area: f64 = pieces.iter().map(Rect::area).sum();
    assert!((area - (12.0 - 1.5)).abs() < 1e-9);
    for p in &pieces {
        assert!(!p.overlaps(&hole, 1e-9) && r.contains_rect(p, 1e-9));
        for q in &pieces {
            assert!(std::ptr::eq(p, q) || !p.overlaps(q, 1e-9));
        }
    }
    assert_eq!(rect_minus(&r, &Rect::new(5.0, 5.0, 6.0, 6.0)), vec![r]);
}

#[test]
fn hm3ds_scene_metrics_find_the_generators_storeys_and_rooms() {
    use crate::episode::split_stats::scene_stats;
    let mut by_storeys: BTreeMap<usize, u64> = BTreeMap::new();
    for seed in 20_000..20_040u64 {
        by_storeys
            .entry(generate_storeyed_house(seed).storeys.len())
            .or_insert(seed);
    }
    for (&n, &seed) in &by_storeys {
        let h = generate_storeyed_house(seed);
        // A start in the first ground-floor room whose centre is navigable picks the interior.
        let mesh = h.mesh_scene(&coarse());
        let nav = NavMesh::build(&mesh.render, &NavMeshParams::default()).unwrap();
        let start = h
            .rooms
            .iter()
            .filter(|r| r.storey == 0)
            .flat_map(|r| r.pieces.iter())
            .map(|[a, b]| nav.snap(&Point3::new((a.x + b.x) / 2.0, (a.y + b.y) / 2.0, 0.0)))
            .find_map(|p| p.filter(|p| p.z < 0.3))
            .unwrap();
        let s = scene_stats(&h.scene_id(), &mesh, &[start], 3).unwrap();
        assert_eq!(s.storeys, n, "seed {seed}: {:?}", s.storey_heights);
        for (k, z) in s.storey_heights.iter().enumerate() {
            assert!(
                (z - h.storeys[k].floor_z).abs() < 0.3,
                "seed {seed}: storey {k} at {z}"
            );
        }
        assert_eq!(s.rooms, h.rooms.len());
        // The interior, not the roof: less than the rooms' floor, more than half of it.
        assert!(s.navigable_area < h.floor_area() && s.navigable_area > 0.5 * h.floor_area());
        assert!(s.navigable_area_agent < s.navigable_area);
        assert!(s.navigation_complexity >= 1.0 && s.clutter > 1.0);
    }
}
