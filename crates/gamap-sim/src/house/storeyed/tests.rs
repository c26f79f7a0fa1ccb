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
        // Each storey's rooms are one component through doorways and open sides (rooms with
        // no wall between them: a room's own pieces, or an open plan).
        for s in 0..n {
            let on: Vec<usize> = h
                .rooms
                .iter()
                .filter(|r| r.storey == s)
                .map(|r| r.index)
                .collect();
            let mut parent: BTreeMap<usize, usize> = on.iter().map(|&r| (r, r)).collect();
            fn root(p: &BTreeMap<usize, usize>, mut x: usize) -> usize {
                while p[&x] != x {
                    x = p[&x];
                }
                x
            }
            let join = |a: usize, b: usize, p: &mut BTreeMap<usize, usize>| {
                let (ra, rb) = (root(p, a), root(p, b));
                p.insert(ra, rb);
            };
            for d in h.doorways.iter().filter(|d| d.storey == s) {
                let [a, b] = d.doorway.rooms;
                assert!(
                    on.contains(&a) && on.contains(&b),
                    "seed {seed}: door across storeys"
                );
                join(a, b, &mut parent);
            }
            for (a, b) in open_sides(&h, s) {
                join(a, b, &mut parent);
            }
            let roots: BTreeSet<usize> = on.iter().map(|&r| root(&parent, r)).collect();
            assert_eq!(
                roots.len(),
                1,
                "seed {seed}: storey {s} falls apart into {roots:?}"
            );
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

/// Pairs of rooms of storey `s` with no wall between them: a wall-free stretch of at least
/// a metre where their pieces meet (found from the scene's wall boxes, not the plan).
fn open_sides(h: &StoreyedHouse, s: usize) -> Vec<(usize, usize)> {
    let floor = h.storeys[s].floor_z;
    let walls: Vec<(Point3<f64>, Point3<f64>)> = h
        .scene
        .primitives
        .iter()
        .filter(|p| p.part == PartKind::Wall)
        .map(|p| p.world_aabb())
        .filter(|(lo, hi)| lo.z < floor + 1.0 && hi.z > floor + 1.0)
        .collect();
    let walled = |p: Point2<f64>| {
        walls.iter().any(|(lo, hi)| {
            p.x >= lo.x - 1e-6 && p.x <= hi.x + 1e-6 && p.y >= lo.y - 1e-6 && p.y <= hi.y + 1e-6
        })
    };
    let rooms: Vec<&StoreyRoom> = h.rooms.iter().filter(|r| r.storey == s).collect();
    let mut out = Vec::new();
    for (i, a) in rooms.iter().enumerate() {
        for b in &rooms[i + 1..] {
            let open = a.pieces.iter().any(|pa| {
                b.pieces.iter().any(|pb| {
                    // Pieces one wall thickness apart along x or y, overlapping ≥ 1 m across.
                    let gap = WALL_THICKNESS;
                    let mut mids = Vec::new();
                    for (lo_a, hi_a, lo_b, hi_b, along_x) in [
                        (pa[0].x, pa[1].x, pb[0].x, pb[1].x, true),
                        (pa[0].y, pa[1].y, pb[0].y, pb[1].y, false),
                    ] {
                        let touch = if (lo_b - hi_a - gap).abs() < 1e-6 {
                            Some(hi_a + gap / 2.0)
                        } else if (lo_a - hi_b - gap).abs() < 1e-6 {
                            Some(hi_b + gap / 2.0)
                        } else {
                            None
                        };
                        if let Some(c) = touch {
                            let (o_lo, o_hi) = if along_x {
                                (pa[0].y.max(pb[0].y), pa[1].y.min(pb[1].y))
                            } else {
                                (pa[0].x.max(pb[0].x), pa[1].x.min(pb[1].x))
                            };
                            if o_hi - o_lo >= 1.0 {
                                let m = 0.5 * (o_lo + o_hi);
                                mids.push(if along_x {
                                    Point2::new(c, m)
                                } else {
                                    Point2::new(m, c)
                                });
                            }
                        }
                    }
                    mids.into_iter().any(|m| !walled(m))
                })
            });
            if open {
                out.push((a.index, b.index));
            }
        }
    }
    out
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
        // Boxes do not cut into any other object's parts (they stand on or beside them).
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
            // The box less 1 cm all round (it may rest on or touch what is beside it; a yawed
            // box's corners reach past its centre's axis-aligned extent, so the yaw's share too).
            let yaw = p.pose.rotation.euler_angles().2.abs();
            let reach = |a: f64, b: f64| a * yaw.cos() + b * yaw.sin();
            let shrink = Vector3::new(
                reach(half_extents.x, half_extents.y) - 0.01,
                reach(half_extents.y, half_extents.x) - 0.01,
                half_extents.z - 0.01,
            );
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
        // Walls make some same-floor path bend well away from the straight line.
        assert!(s.navigation_complexity > 1.5 && s.clutter > 1.0, "{s:?}");
    }
}
