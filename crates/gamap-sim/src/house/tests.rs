//! Invariants of generated houses, checked against independent computations from the scene.

use std::collections::VecDeque;

use nalgebra::Point2;
use proptest::prelude::*;

use super::*;
use crate::scene::{InstanceId, PartKind};
use gamap_task::task::Category;

/// World footprint (xy min, xy max) and z range of an instance, from its primitives' boxes.
#[derive(Clone, Copy, Debug)]
struct Footprint {
    lo: Point2<f64>,
    hi: Point2<f64>,
    zmin: f64,
    zmax: f64,
}

fn footprint(h: &House, id: InstanceId) -> Footprint {
    let mut fp = Footprint {
        lo: Point2::new(f64::INFINITY, f64::INFINITY),
        hi: Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
        zmin: f64::INFINITY,
        zmax: f64::NEG_INFINITY,
    };
    for p in h.scene.primitives_of(id) {
        let (a, b) = p.world_aabb();
        fp.lo = Point2::new(fp.lo.x.min(a.x), fp.lo.y.min(a.y));
        fp.hi = Point2::new(fp.hi.x.max(b.x), fp.hi.y.max(b.y));
        fp.zmin = fp.zmin.min(a.z);
        fp.zmax = fp.zmax.max(b.z);
    }
    fp
}

fn overlap(a: &Footprint, b: &Footprint, eps: f64) -> bool {
    a.lo.x < b.hi.x - eps && b.lo.x < a.hi.x - eps && a.lo.y < b.hi.y - eps && b.lo.y < a.hi.y - eps
}

fn objects(h: &House) -> Vec<(Category, Option<usize>, Footprint)> {
    h.objects()
        .map(|i| (i.category, i.room, footprint(h, i.id)))
        .collect()
}

fn rooms_connected(h: &House) -> bool {
    let n = h.rooms.len();
    let mut seen = vec![false; n];
    let mut queue = VecDeque::from([0usize]);
    seen[0] = true;
    while let Some(r) = queue.pop_front() {
        for d in &h.doorways {
            if let Some(k) = d.rooms.iter().position(|x| *x == r) {
                let o = d.rooms[1 - k];
                if !seen[o] {
                    seen[o] = true;
                    queue.push_back(o);
                }
            }
        }
    }
    seen.iter().all(|s| *s)
}

/// Overlaps the issue allows: rugs lie under things, chairs tuck under tables and desks, and
/// objects standing on others start at or above the other's top.
fn overlap_allowed(a: (Category, &Footprint), b: (Category, &Footprint)) -> bool {
    let tuck = |x: Category, y: Category| {
        x == Category::Chair && matches!(y, Category::Table | Category::Desk)
    };
    a.0 == Category::Rug
        || b.0 == Category::Rug
        || tuck(a.0, b.0)
        || tuck(b.0, a.0)
        || a.1.zmin >= b.1.zmax - 1e-6
        || b.1.zmin >= a.1.zmax - 1e-6
}

fn check_layout(h: &House) -> Result<(), String> {
    if !rooms_connected(h) {
        return Err(format!("seed {}: rooms not connected", h.seed));
    }
    let objs = objects(h);
    for (i, (ca, ra, fa)) in objs.iter().enumerate() {
        let room = ra.ok_or_else(|| format!("seed {}: {ca} without room", h.seed))?;
        let r = &h.rooms[room];
        if fa.lo.x < r.min.x - 1e-6
            || fa.lo.y < r.min.y - 1e-6
            || fa.hi.x > r.max.x + 1e-6
            || fa.hi.y > r.max.y + 1e-6
        {
            return Err(format!("seed {}: {ca} outside room {room}", h.seed));
        }
        for d in &h.doorways {
            let (lo, hi) = d.clearance_zone();
            let zone = Footprint {
                lo,
                hi,
                zmin: 0.0,
                zmax: 3.0,
            };
            if overlap(fa, &zone, 1e-6) {
                return Err(format!("seed {}: {ca} blocks a doorway", h.seed));
            }
        }
        for (cb, _, fb) in &objs[i + 1..] {
            if overlap(fa, fb, 1e-6) && !overlap_allowed((*ca, fa), (*cb, fb)) {
                return Err(format!("seed {}: {ca} overlaps {cb}", h.seed));
            }
        }
    }
    Ok(())
}

#[test]
fn same_seed_same_house_and_seeds_differ() {
    for seed in [0u64, 1, 42, 987_654_321] {
        let a = generate_house(seed);
        let b = generate_house(seed);
        assert_eq!(a, b, "seed {seed} not deterministic");
        assert_eq!(a.scene, b.scene);
        assert_eq!(a.seed, seed);
    }
    let a = generate_house(5);
    let b = generate_house(6);
    assert_ne!(a.scene, b.scene);
    assert_ne!(a.floor_area(), b.floor_area());
}

#[test]
fn floor_area_and_room_count_stay_in_range_and_vary() {
    let mut areas = Vec::new();
    let mut room_counts = std::collections::BTreeSet::new();
    for seed in 0..200u64 {
        let h = generate_house(seed);
        let a = h.floor_area();
        assert!((40.0..=150.0).contains(&a), "seed {seed}: area {a}");
        // Independent recomputation from the room rectangles.
        let again: f64 = h
            .rooms
            .iter()
            .map(|r| (r.max.x - r.min.x) * (r.max.y - r.min.y))
            .sum();
        assert!((a - again).abs() < 1e-9);
        assert!(
            (3..=9).contains(&h.rooms.len()),
            "seed {seed}: {} rooms",
            h.rooms.len()
        );
        for (i, r) in h.rooms.iter().enumerate() {
            assert_eq!(r.index, i);
        }
        room_counts.insert(h.rooms.len());
        areas.push(a);
    }
    let min = areas.iter().copied().fold(f64::INFINITY, f64::min);
    let max = areas.iter().copied().fold(0.0, f64::max);
    assert!(min < 65.0 && max > 115.0, "areas not varied: {min}..{max}");
    assert!(
        room_counts.len() >= 4,
        "room counts not varied: {room_counts:?}"
    );
}

#[test]
fn rooms_are_connected_by_real_openings() {
    for seed in 0..60u64 {
        let h = generate_house(seed);
        assert!(rooms_connected(&h), "seed {seed}");
        for d in &h.doorways {
            assert!(d.width >= 0.9 - 1e-9, "seed {seed}: door {}", d.width);
            // The doorway centre lies on the wall between its two rooms: each room's interior
            // is half a wall thickness away across the wall and spans the opening along it.
            for &r in &d.rooms {
                let room = &h.rooms[r];
                let (across, lo, hi, along) = if d.normal_along_x {
                    let gap = (room.min.x - d.center.x)
                        .abs()
                        .min((room.max.x - d.center.x).abs());
                    (gap, room.min.y, room.max.y, d.center.y)
                } else {
                    let gap = (room.min.y - d.center.y)
                        .abs()
                        .min((room.max.y - d.center.y).abs());
                    (gap, room.min.x, room.max.x, d.center.x)
                };
                assert!((across - 0.05).abs() < 1e-6, "seed {seed}: door off wall");
                assert!(along - d.width / 2.0 >= lo - 1e-6 && along + d.width / 2.0 <= hi + 1e-6);
            }
            // No wall primitive crosses the opening below the lintel.
            for p in &h.scene.primitives {
                if p.part != PartKind::Wall {
                    continue;
                }
                let (a, b) = p.world_aabb();
                let c = d.center;
                let inside = a.x < c.x && c.x < b.x && a.y < c.y && c.y < b.y;
                assert!(!inside, "seed {seed}: wall fills a doorway");
            }
            // A lintel above the door.
            let lintel = h.scene.primitives.iter().any(|p| {
                let (a, b) = p.world_aabb();
                p.part == PartKind::Lintel
                    && a.x <= d.center.x
                    && d.center.x <= b.x
                    && a.y <= d.center.y
                    && d.center.y <= b.y
                    && (2.0 - 1e-9..=2.1 + 1e-9).contains(&a.z)
            });
            assert!(lintel, "seed {seed}: doorway without lintel");
        }
    }
}

#[test]
fn structure_has_walls_floors_and_ceilings_of_the_right_size() {
    for seed in 0..20u64 {
        let h = generate_house(seed);
        let ch = h.scene.ceiling_height;
        assert!((2.5..=2.8).contains(&ch));
        for p in &h.scene.primitives {
            let (a, b) = p.world_aabb();
            match p.part {
                PartKind::Wall => {
                    let thick = (b.x - a.x).min(b.y - a.y);
                    assert!((thick - 0.1).abs() < 1e-9, "wall thickness {thick}");
                    assert!(a.z.abs() < 1e-9 && (b.z - ch).abs() < 1e-9);
                }
                PartKind::Floor => assert!(b.z.abs() < 1e-12, "floor top {}", b.z),
                PartKind::Ceiling => assert!((a.z - ch).abs() < 1e-9),
                _ => {}
            }
        }
        for r in 0..h.rooms.len() {
            for cat in [Category::Floor, Category::Ceiling] {
                assert_eq!(
                    h.objects_in_room_any(r, cat),
                    1,
                    "seed {seed} room {r} {cat}"
                );
            }
        }
        // Exterior walls close the house: sample points just outside every room boundary that
        // is also the house boundary are covered by a wall.
        let (bmin, bmax) = (h.scene.bounds_min, h.scene.bounds_max);
        let walls: Vec<_> = h
            .scene
            .primitives
            .iter()
            .filter(|p| p.part == PartKind::Wall)
            .map(|p| p.world_aabb())
            .collect();
        let covered = |x: f64, y: f64| {
            walls
                .iter()
                .any(|(a, b)| a.x <= x && x <= b.x && a.y <= y && y <= b.y)
        };
        let steps = 200;
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            let x = bmin.x + t * (bmax.x - bmin.x);
            let y = bmin.y + t * (bmax.y - bmin.y);
            assert!(
                covered(x, bmin.y + 0.01) && covered(x, bmax.y - 0.01),
                "seed {seed}"
            );
            assert!(
                covered(bmin.x + 0.01, y) && covered(bmax.x - 0.01, y),
                "seed {seed}"
            );
        }
    }
}

impl House {
    /// Any instance (structure included) of a category in a room.
    fn objects_in_room_any(&self, room: usize, category: Category) -> usize {
        self.scene
            .instances
            .iter()
            .filter(|i| i.room == Some(room) && i.category == category)
            .count()
    }
}

#[test]
fn objects_stay_in_rooms_do_not_overlap_and_leave_doorways_free() {
    for seed in 0..80u64 {
        let h = generate_house(seed);
        if let Err(e) = check_layout(&h) {
            panic!("{e}\n{}", h.summary());
        }
    }
}

#[test]
fn goal_categories_are_common_and_rooms_hold_their_defining_furniture() {
    let n = 100u64;
    let mut counts = [0usize; 6];
    let mut prims = 0usize;
    for seed in 0..n {
        let h = generate_house(seed);
        for (k, c) in Category::GOALS.iter().enumerate() {
            if !h.scene.instances_of(*c).is_empty() {
                counts[k] += 1;
            }
        }
        for r in &h.rooms {
            match r.kind {
                RoomKind::Bedroom => assert!(
                    h.objects_in_room(r.index, Category::Bed) >= 1,
                    "seed {seed}"
                ),
                RoomKind::Bathroom => {
                    assert!(
                        h.objects_in_room(r.index, Category::Toilet) >= 1,
                        "seed {seed}"
                    )
                }
                RoomKind::Office => assert!(
                    h.objects_in_room(r.index, Category::Desk) >= 1,
                    "seed {seed}"
                ),
                _ => {}
            }
        }
        prims += h.scene.primitives.len();
        assert!(
            h.scene.primitives.len() < 650,
            "seed {seed}: {} primitives",
            h.scene.primitives.len()
        );
    }
    for (k, c) in Category::GOALS.iter().enumerate() {
        assert!(
            counts[k] as f64 >= 0.6 * n as f64,
            "{c} in only {} of {n} houses",
            counts[k]
        );
    }
    assert!(
        prims as f64 / n as f64 <= 400.0,
        "mean primitives {}",
        prims as f64 / n as f64
    );
}

fn parts_of(h: &House, id: InstanceId) -> Vec<PartKind> {
    let mut v: Vec<PartKind> = h.scene.primitives_of(id).map(|p| p.part).collect();
    v.sort();
    v
}

fn count(parts: &[PartKind], k: PartKind) -> usize {
    parts.iter().filter(|p| **p == k).count()
}

#[test]
fn goal_objects_have_their_named_parts() {
    use PartKind as P;
    let mut seen_tilted_leaf = false;
    for seed in 0..30u64 {
        let h = generate_house(seed);
        for inst in h.objects() {
            let parts = parts_of(&h, inst.id);
            assert!(!parts.is_empty(), "{} without parts", inst.category);
            let has = |k| count(&parts, k) >= 1;
            match inst.category {
                Category::Chair => {
                    assert!(has(P::Seat) && has(P::Backrest) && count(&parts, P::Leg) == 4);
                    let arms = count(&parts, P::Armrest);
                    assert!(arms == 0 || arms == 4, "armrests {arms}");
                }
                Category::Sofa => {
                    assert!(has(P::SofaBase) && count(&parts, P::Armrest) == 2);
                    assert!((2..=3).contains(&count(&parts, P::SeatCushion)));
                    assert_eq!(count(&parts, P::SeatCushion), count(&parts, P::BackCushion));
                    assert_eq!(count(&parts, P::Leg), 4);
                }
                Category::Bed => {
                    assert!(has(P::BedFrame) && has(P::Mattress) && has(P::Headboard));
                    assert!((1..=2).contains(&count(&parts, P::Pillow)));
                    assert!(count(&parts, P::Footboard) <= 1 && count(&parts, P::Blanket) <= 1);
                }
                Category::Toilet => {
                    assert!(has(P::Bowl) && has(P::ToiletSeat) && has(P::Lid) && has(P::Tank))
                }
                Category::TvMonitor => {
                    assert!(count(&parts, P::Screen) == 1 && has(P::Bezel) && has(P::Stand))
                }
                Category::Plant => {
                    assert!(has(P::Pot) && has(P::Soil) && has(P::Stem));
                    assert!(count(&parts, P::Leaves) >= 4);
                    for p in h
                        .scene
                        .primitives_of(inst.id)
                        .filter(|p| p.part == P::Leaves)
                    {
                        let up = p.pose.rotation * nalgebra::Vector3::z();
                        if up.z < 0.999 {
                            seen_tilted_leaf = true;
                        }
                    }
                }
                Category::Table => assert!(has(P::Tabletop) && has(P::Leg)),
                Category::Rug => assert_eq!(parts, vec![P::RugSurface]),
                Category::Lamp => assert!(has(P::LampBase) && has(P::Pole) && has(P::Shade)),
                Category::Bathtub => assert!(count(&parts, P::Tub) == 5),
                Category::Shelf => {
                    assert!(count(&parts, P::SidePanel) == 2 && count(&parts, P::ShelfBoard) >= 3)
                }
                Category::Stove => assert_eq!(count(&parts, P::Burner), 4),
                Category::Sink => assert!(has(P::Basin) && has(P::Faucet)),
                Category::Wardrobe | Category::Refrigerator => {
                    assert!(has(P::Body) && has(P::Door) && has(P::Handle))
                }
                _ => assert!(has(P::Body) || has(P::Tabletop)),
            }
        }
    }
    assert!(seen_tilted_leaf);
}

#[test]
fn dimensions_are_realistic() {
    for seed in 0..30u64 {
        let h = generate_house(seed);
        for inst in h.objects() {
            let fp = footprint(&h, inst.id);
            let top_of = |k: PartKind| {
                h.scene
                    .primitives_of(inst.id)
                    .filter(|p| p.part == k)
                    .map(|p| p.world_aabb().1.z)
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            match inst.category {
                Category::Chair => {
                    let s = top_of(PartKind::Seat);
                    assert!((0.42..=0.48 + 1e-9).contains(&s), "seat {s}");
                }
                Category::Table if top_of(PartKind::Tabletop) > 0.6 => {
                    let t = top_of(PartKind::Tabletop);
                    assert!((0.72..=0.76 + 1e-9).contains(&t), "table {t}");
                }
                Category::Bed => {
                    let m: Vec<_> = h
                        .scene
                        .primitives_of(inst.id)
                        .filter(|p| p.part == PartKind::Mattress)
                        .map(|p| p.shape.local_half_extents())
                        .collect();
                    let (a, b) = (2.0 * m[0].x, 2.0 * m[0].y);
                    let (long, short) = (a.max(b), a.min(b));
                    assert!((1.9..=2.1).contains(&long), "bed length {long}");
                    assert!((0.9..=2.0).contains(&short), "bed width {short}");
                }
                Category::TvMonitor => {
                    let s = h
                        .scene
                        .primitives_of(inst.id)
                        .find(|p| p.part == PartKind::Screen)
                        .map(|p| p.pose.translation.vector.z);
                    let z = s.unwrap_or(0.0);
                    assert!((0.9..=1.25).contains(&z), "screen centre {z}");
                }
                _ => {}
            }
            assert!(fp.zmin >= -1e-9, "{} below the floor", inst.category);
            assert!(
                fp.zmax < h.scene.ceiling_height,
                "{} above the ceiling",
                inst.category
            );
        }
    }
}

#[test]
fn objects_face_into_their_rooms_and_materials_are_distinct() {
    for seed in 0..20u64 {
        let h = generate_house(seed);
        for inst in h.objects() {
            let r = &h.rooms[inst.room.unwrap_or(0)];
            if matches!(
                inst.category,
                Category::Bed | Category::Sofa | Category::Toilet | Category::Wardrobe
            ) {
                // Back to a wall: one step forward from the centre stays inside the room, and
                // the footprint touches the wall behind.
                let fwd = Point2::new(inst.yaw.cos(), inst.yaw.sin());
                let fp = footprint(&h, inst.id);
                let back_gap = if fwd.x > 0.5 {
                    fp.lo.x - r.min.x
                } else if fwd.x < -0.5 {
                    r.max.x - fp.hi.x
                } else if fwd.y > 0.5 {
                    fp.lo.y - r.min.y
                } else {
                    r.max.y - fp.hi.y
                };
                assert!(
                    (0.0..0.1).contains(&back_gap),
                    "{} back gap {back_gap}",
                    inst.category
                );
                let c = Point2::new(0.5 * (fp.lo.x + fp.hi.x), 0.5 * (fp.lo.y + fp.hi.y));
                assert!(
                    (c - inst.position).norm() < 1e-6,
                    "position is not the footprint centre"
                );
            }
        }
        let mut seeds: Vec<u32> = h.scene.primitives.iter().map(|p| p.material.seed).collect();
        let n = seeds.len();
        seeds.sort();
        seeds.dedup();
        assert_eq!(seeds.len(), n, "material seeds repeat");
    }
}

#[test]
fn chairs_differ_and_parts_share_their_objects_palette() {
    let mut signatures = Vec::new();
    for seed in 0..10u64 {
        let h = generate_house(seed);
        for id in h.scene.instances_of(Category::Chair) {
            let seat = h
                .scene
                .primitives_of(id)
                .find(|p| p.part == PartKind::Seat)
                .map(|p| (p.shape.local_half_extents(), p.material.color));
            let back = h
                .scene
                .primitives_of(id)
                .find(|p| p.part == PartKind::Backrest)
                .map(|p| p.material.color);
            let (sig, color) = seat.unwrap_or_default();
            assert_eq!(back, Some(color), "seat and backrest colours differ");
            signatures.push(sig);
        }
    }
    let n = signatures.len();
    assert!(n > 10);
    for i in 0..n {
        for j in i + 1..n {
            assert_ne!(signatures[i], signatures[j], "two chairs alike");
        }
    }
}

#[test]
fn instance_ids_are_consistent() {
    for seed in 0..30u64 {
        let h = generate_house(seed);
        for (i, inst) in h.scene.instances.iter().enumerate() {
            assert_eq!(inst.id, InstanceId(i as u16 + 1));
            assert!(
                h.scene.primitives_of(inst.id).next().is_some(),
                "empty instance"
            );
        }
        for p in &h.scene.primitives {
            assert!(h.scene.instance(p.instance).is_some());
        }
        assert!(h.scene.instances.len() < 1000, "too many instances");
    }
}

/// Free space for the generator's 0.6 m passages over the whole house at 5 cm, from walls and
/// object footprints: one component holds nearly all of every room's walkable floor. Centres
/// keep 0.27 m from obstacles, so a 0.6 m gap always holds a cell centre at this resolution.
#[test]
fn an_agent_reaches_every_room_and_most_of_its_floor() {
    let radius = 0.27;
    let cell = 0.05;
    for seed in 0..40u64 {
        let h = generate_house(seed);
        let (bmin, bmax) = (h.scene.bounds_min, h.scene.bounds_max);
        let nx = ((bmax.x - bmin.x) / cell) as usize;
        let ny = ((bmax.y - bmin.y) / cell) as usize;
        let mut obstacles: Vec<(Point2<f64>, Point2<f64>)> = h
            .scene
            .primitives
            .iter()
            .filter(|p| p.part == PartKind::Wall)
            .map(|p| {
                let (a, b) = p.world_aabb();
                (a.xy(), b.xy())
            })
            .collect();
        for inst in h.objects().filter(|i| i.category != Category::Rug) {
            let fp = footprint(&h, inst.id);
            obstacles.push((fp.lo, fp.hi));
        }
        let centre = |i: usize, j: usize| {
            Point2::new(
                bmin.x + (i as f64 + 0.5) * cell,
                bmin.y + (j as f64 + 0.5) * cell,
            )
        };
        let mut free = vec![false; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let c = centre(i, j);
                let inside = h.room_at(c).is_some()
                    || h.doorways.iter().any(|d| {
                        let (lo, hi) = d.clearance_zone();
                        lo.x <= c.x && c.x <= hi.x && lo.y <= c.y && c.y <= hi.y
                    });
                free[j * nx + i] = inside
                    && obstacles.iter().all(|(lo, hi)| {
                        let dx = (lo.x - c.x).max(0.0).max(c.x - hi.x);
                        let dy = (lo.y - c.y).max(0.0).max(c.y - hi.y);
                        dx * dx + dy * dy >= radius * radius
                    });
            }
        }
        // Start in the first doorway: it is free by construction.
        let d0 = h.doorways[0].center;
        let start = ((d0.y - bmin.y) / cell) as usize * nx + ((d0.x - bmin.x) / cell) as usize;
        assert!(free[start], "seed {seed}: doorway blocked");
        let mut seen = vec![false; nx * ny];
        let mut queue = VecDeque::from([start]);
        seen[start] = true;
        while let Some(k) = queue.pop_front() {
            let (i, j) = (k % nx, k / nx);
            let mut nb = Vec::new();
            if i > 0 {
                nb.push(k - 1)
            }
            if i + 1 < nx {
                nb.push(k + 1)
            }
            if j > 0 {
                nb.push(k - nx)
            }
            if j + 1 < ny {
                nb.push(k + nx)
            }
            for n in nb {
                if free[n] && !seen[n] {
                    seen[n] = true;
                    queue.push_back(n);
                }
            }
        }
        for r in &h.rooms {
            let (mut total, mut reached) = (0usize, 0usize);
            for j in 0..ny {
                for i in 0..nx {
                    let k = j * nx + i;
                    if free[k] && r.contains(centre(i, j)) {
                        total += 1;
                        reached += usize::from(seen[k]);
                    }
                }
            }
            assert!(total > 0, "seed {seed}: room {} has no free floor", r.index);
            if (reached as f64) < 0.9 * total as f64 {
                for j in 0..ny {
                    let row: String = (0..nx)
                        .map(|i| {
                            let k = j * nx + i;
                            if !r.contains(centre(i, j)) {
                                ' '
                            } else if seen[k] {
                                'o'
                            } else if free[k] {
                                'X'
                            } else {
                                '.'
                            }
                        })
                        .collect();
                    if !row.trim().is_empty() {
                        eprintln!("{row}");
                    }
                }
            }
            assert!(
                reached as f64 >= 0.9 * total as f64,
                "seed {seed}: room {} only {reached}/{total} reachable\n{}",
                r.index,
                h.summary()
            );
        }
    }
}

#[test]
fn top_down_image_is_north_up_and_shows_rooms_and_objects() {
    let h = generate_house(3);
    let ppm = 20.0;
    let map = h.top_down_map(ppm);
    let img = h.top_down_image(ppm);
    assert_eq!((img.width(), img.height()), (map.width, map.height));
    let w = h.scene.bounds_max.x - h.scene.bounds_min.x;
    assert!((map.width as f64 - w * ppm).abs() <= 1.0);
    // North up: the pixel for the max-Y corner is row 0.
    let top_left = map.world_to_pixel(Point2::new(h.scene.bounds_min.x, h.scene.bounds_max.y));
    assert!((top_left.x + 0.5).abs() < 1e-9 && (top_left.y + 0.5).abs() < 1e-9);
    let p = Point2::new(1.234, 2.345);
    assert!((map.pixel_to_world(map.world_to_pixel(p)) - p).norm() < 1e-9);
    // The centre pixel of a bed shows the bed colour; a free spot of a room shows its floor.
    let bed = h.scene.instances_of(Category::Bed)[0];
    let fp = footprint(&h, bed);
    let c = Point2::new(0.5 * (fp.lo.x + fp.hi.x), 0.5 * (fp.lo.y + fp.hi.y));
    let (u, v) = map.pixel_of(c).expect("bed inside the image");
    assert_eq!(
        img.get_pixel(u, v).0,
        topdown::category_color(Category::Bed)
    );
    // A wall piece's centre is dark.
    let wall = h
        .scene
        .primitives
        .iter()
        .find(|p| p.part == PartKind::Wall)
        .expect("walls");
    let (a, b) = wall.world_aabb();
    let (u, v) = map
        .pixel_of(nalgebra::center(&a, &b).xy())
        .expect("wall inside");
    assert_eq!(
        img.get_pixel(u, v).0,
        topdown::category_color(Category::Wall)
    );
    // Nonsense resolutions are clamped, not a panic.
    let tiny = h.top_down_image(f64::NAN);
    assert!(tiny.width() > 0);
}

#[test]
fn summary_lists_every_room_and_kind_names_round_trip() {
    let h = generate_house(11);
    let s = h.summary();
    for r in &h.rooms {
        assert!(s.contains(&format!("room {} {}", r.index, r.kind)), "{s}");
    }
    for k in RoomKind::ALL {
        assert_eq!(k.name().parse::<RoomKind>().unwrap(), *k);
        let json = serde_json::to_string(k).unwrap();
        assert_eq!(json, format!("\"{}\"", k.name()));
    }
    assert!(
        "garage"
            .parse::<RoomKind>()
            .unwrap_err()
            .to_string()
            .contains("living_room")
    );
    let json = serde_json::to_string(&h.rooms).unwrap();
    let back: Vec<Room> = serde_json::from_str(&json).unwrap();
    for (a, b) in back.iter().zip(&h.rooms) {
        // serde_json's default float parser may differ in the last bit.
        assert_eq!((a.index, a.kind), (b.index, b.kind));
        assert!((a.min - b.min).norm() < 1e-12 && (a.max - b.max).norm() < 1e-12);
    }
    assert_eq!(h.room_at(Point2::new(-5.0, -5.0)), None);
    let r = &h.rooms[0];
    let inside = Point2::new(0.5 * (r.min.x + r.max.x), 0.5 * (r.min.y + r.max.y));
    assert_eq!(h.room_at(inside), Some(0));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]
    #[test]
    fn any_seed_gives_a_valid_house(seed in any::<u64>()) {
        let h = generate_house(seed);
        prop_assert!((40.0..=150.0).contains(&h.floor_area()));
        prop_assert!(check_layout(&h).is_ok(), "{:?}", check_layout(&h));
        prop_assert_eq!(&h, &generate_house(seed));
    }
}

#[test]
#[ignore]
fn stats() {
    let t = std::time::Instant::now();
    let n = 300u64;
    let mut counts = [0usize; 6];
    let mut tubs = 0;
    let mut prims = Vec::new();
    for seed in 0..n {
        let h = generate_house(seed);
        for (k, c) in Category::GOALS.iter().enumerate() {
            if !h.scene.instances_of(*c).is_empty() {
                counts[k] += 1;
            }
        }
        prims.push(h.scene.primitives.len());
        tubs += usize::from(!h.scene.instances_of(Category::Bathtub).is_empty());
        if let Err(e) = check_layout(&h) {
            println!("{e}");
        }
    }
    prims.sort();
    println!(
        "{:?} tubs {tubs} per house {:?}",
        counts,
        t.elapsed() / n as u32
    );
    println!(
        "prims median {} max {} mean {}",
        prims[prims.len() / 2],
        prims[prims.len() - 1],
        prims.iter().sum::<usize>() / prims.len()
    );
    for seed in [3u64, 4] {
        let h = generate_house(seed);
        h.top_down_image(40.0)
            .save(std::env::temp_dir().join(format!("house_{seed}.png")))
            .unwrap();
        println!("{}", h.summary());
    }
}

#[test]
fn living_room_tv_and_sofa_face_each_other() {
    let mut pairs = 0;
    for seed in 0..40u64 {
        let h = generate_house(seed);
        for r in h.rooms.iter().filter(|r| r.kind == RoomKind::LivingRoom) {
            let find = |c: Category| {
                h.objects()
                    .find(|i| i.room == Some(r.index) && i.category == c)
            };
            if let (Some(sofa), Some(tv)) = (find(Category::Sofa), find(Category::TvMonitor)) {
                let to_tv = tv.position - sofa.position;
                let sofa_fwd = nalgebra::Vector2::new(sofa.yaw.cos(), sofa.yaw.sin());
                let tv_fwd = nalgebra::Vector2::new(tv.yaw.cos(), tv.yaw.sin());
                assert!(
                    sofa_fwd.dot(&to_tv) > 0.0 && tv_fwd.dot(&-to_tv) > 0.0,
                    "seed {seed}"
                );
                pairs += 1;
            }
        }
    }
    assert!(pairs >= 30, "only {pairs} sofa/TV pairs");
}
