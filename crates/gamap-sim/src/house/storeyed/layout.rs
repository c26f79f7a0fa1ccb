//! The plan of a multi-storey house: one footprint for every storey, a stair hall along one
//! long exterior wall carrying the flights, and per storey its own subdivision of the rest into
//! cells, grouped into rooms (L-shapes, open-plan living/kitchen/dining, closets carved out of
//! bedrooms), with doorways along a spanning tree. Built in a canonical frame (long side along
//! X, hall at the south wall); the house is turned afterwards.

use nalgebra::Point2;

use super::super::floorplan::{self, JAMB, MIN_CELL, Rect, WALL_THICKNESS, snap};
use super::super::{Doorway, RoomKind};
use gamap_task::rng::SimRng;

/// Floor slab between storeys (a storey's ceiling and the next one's floor), metres.
pub const SLAB: f64 = 0.2;
/// Highest riser allowed: habitat's navmesh climbs 0.2 m (one 0.2 m cell), with margin for
/// the voxelisation.
pub const MAX_RISER: f64 = 0.185;
/// Landing kept clear before a flight's first step and after its last, metres.
pub(crate) const LANDING: f64 = 1.0;
/// Total rooms a house may have (the issue asks for 6-16, median about 10).
pub(crate) const ROOM_RANGE: (usize, usize) = (6, 16);

/// One straight flight of stairs in the hall's stair band, from storey `from` to `from + 1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Flight {
    pub from: usize,
    /// X of the first riser (the foot of the flight).
    pub low_x: f64,
    /// X of the last riser (where the upper floor begins).
    pub high_x: f64,
    /// Risers, the last one onto the upper floor.
    pub risers: usize,
    pub riser: f64,
    pub going: f64,
}

impl Flight {
    /// +1 when the flight rises towards +X.
    pub fn dir(&self) -> f64 {
        (self.high_x - self.low_x).signum()
    }
    /// The flight's extent along X, `(min, max)`.
    pub fn span(&self) -> (f64, f64) {
        (self.low_x.min(self.high_x), self.low_x.max(self.high_x))
    }
}

/// One storey's cells and rooms.
#[derive(Clone, Debug)]
pub(crate) struct StoreyPlan {
    /// Cells between wall centre lines.
    pub cells: Vec<Rect>,
    /// Room (index into `kinds`) of each cell.
    pub room_of_cell: Vec<usize>,
    /// Kind of each room of this storey.
    pub kinds: Vec<RoomKind>,
    /// Cell pairs with no wall between them (one room's pieces, or an open plan).
    pub open: Vec<(usize, usize)>,
    /// Doorways; `rooms` holds cell indices.
    pub doors: Vec<Doorway>,
    /// The hall's cell, if the house has a hall.
    pub hall: Option<usize>,
}

impl StoreyPlan {
    pub fn is_open(&self, a: usize, b: usize) -> bool {
        self.open.contains(&(a.min(b), a.max(b)))
    }
    /// The room's largest cell: it is furnished as the room's kind, the others as passages.
    pub fn main_cell(&self, room: usize) -> usize {
        let mut best = usize::MAX;
        for (c, r) in self.room_of_cell.iter().enumerate() {
            if *r == room && (best == usize::MAX || self.cells[c].area() > self.cells[best].area())
            {
                best = c;
            }
        }
        best
    }
}

/// The whole house before geometry.
#[derive(Clone, Debug)]
pub(crate) struct Layout {
    /// Outer wall centre lines (every storey's cells lie inside).
    pub outer: Rect,
    /// Clear height of every storey.
    pub ceiling_height: f64,
    /// Floor-to-floor height.
    pub storey_height: f64,
    /// Width of the stair band from the exterior wall's centre line.
    pub stair_band: f64,
    pub flights: Vec<Flight>,
    pub storeys: Vec<StoreyPlan>,
}

/// The layout for `seed`: retries sub-streams until every constraint holds.
pub(crate) fn make_layout(seed: u64) -> Layout {
    for attempt in 0..400 {
        let mut rng = SimRng::stream(seed, &format!("storeyed/plan/{attempt}"));
        if let Some(layout) = try_layout(&mut rng, seed, attempt) {
            return layout;
        }
    }
    // Practically unreachable (a test draws hundreds of seeds, none gets here): a fixed
    // one-storey plan, 5 rooms (one fewer than the range asks) joined by doors.
    let mut rng = SimRng::stream(seed, "storeyed/plan/fallback");
    fallback(&mut rng)
}

fn fallback(rng: &mut SimRng) -> Layout {
    let outer = Rect::new(0.0, 0.0, 9.0, 7.0);
    let cells = vec![
        Rect::new(0.0, 0.0, 4.5, 3.5),
        Rect::new(4.5, 0.0, 9.0, 3.5),
        Rect::new(0.0, 3.5, 3.0, 7.0),
        Rect::new(3.0, 3.5, 6.0, 7.0),
        Rect::new(6.0, 3.5, 9.0, 7.0),
    ];
    let kinds = vec![
        RoomKind::LivingRoom,
        RoomKind::Kitchen,
        RoomKind::Bedroom,
        RoomKind::Bathroom,
        RoomKind::Bedroom,
    ];
    let mut plan = StoreyPlan {
        room_of_cell: (0..cells.len()).collect(),
        cells,
        kinds,
        open: Vec::new(),
        doors: Vec::new(),
        hall: None,
    };
    plan.doors = doorways(rng, &plan).unwrap_or_default();
    Layout {
        outer,
        ceiling_height: 2.6,
        storey_height: 2.6 + SLAB,
        stair_band: 0.0,
        flights: Vec::new(),
        storeys: vec![plan],
    }
}

fn try_layout(rng: &mut SimRng, seed: u64, attempt: usize) -> Option<Layout> {
    // Storeys: HM3D's val scenes have a median of 2 (REFERENCE.md).
    let u = rng.unit();
    let n_storeys: usize = if u < 0.25 {
        1
    } else if u < 0.8 {
        2
    } else {
        3
    };
    let ceiling_height = (rng.range(2.5, 2.7) * 100.0).round() / 100.0;
    let storey_height = ceiling_height + SLAB;
    let risers = (storey_height / MAX_RISER).ceil() as usize;
    let riser = storey_height / risers as f64;
    let going = (rng.range(0.25, 0.28) * 100.0).round() / 100.0;
    let run = (risers - 1) as f64 * going;
    // Area of one storey's footprint (centre lines), so that the house's floor area and
    // navigable area spread like HM3D val's (31-292 m² navigable, median 87).
    let area = match n_storeys {
        1 => rng.range(55.0, 140.0),
        2 => rng.range(45.0, 100.0),
        _ => rng.range(38.0, 75.0),
    };
    let aspect = rng.range(1.0, 1.9);
    let mut w = (area * aspect).sqrt();
    let landing_between = rng.range(LANDING, 1.3);
    let flights_len =
        (n_storeys - 1) as f64 * run + (n_storeys.max(2) - 2) as f64 * landing_between;
    if n_storeys > 1 {
        w = w.max(flights_len + 2.0 * LANDING + 0.4);
    }
    let w = snap(w);
    let d = snap(area / w);
    let has_hall = n_storeys > 1 || rng.chance(0.4);
    let (stair_band, hall_width) = if n_storeys > 1 {
        let band = snap(rng.range(1.0, 1.2));
        (band, snap(band + rng.range(1.0, 1.3)))
    } else if has_hall {
        (0.0, snap(rng.range(1.2, 1.5)))
    } else {
        (0.0, 0.0)
    };
    if d - hall_width < MIN_CELL + 0.4 || w < 2.0 * MIN_CELL {
        return None;
    }
    let outer = Rect::new(0.0, 0.0, w, d);
    let mut flights = Vec::new();
    if n_storeys > 1 {
        let start = rng.range(LANDING + 0.2, w - LANDING - 0.2 - flights_len);
        let plus_x = rng.chance(0.5);
        let mut x = if plus_x { start } else { w - start };
        let dir = if plus_x { 1.0 } else { -1.0 };
        for from in 0..n_storeys - 1 {
            let low_x = x;
            let high_x = x + dir * run;
            flights.push(Flight {
                from,
                low_x,
                high_x,
                risers,
                riser,
                going,
            });
            x = high_x + dir * landing_between;
        }
    }
    let region = Rect::new(0.0, hall_width, w, d);
    let mut storeys = Vec::new();
    for s in 0..n_storeys {
        let mut srng = SimRng::stream(seed, &format!("storeyed/plan/{attempt}/storey/{s}"));
        storeys.push(storey_plan(
            &mut srng, s, n_storeys, &outer, &region, has_hall,
        )?);
    }
    let rooms: usize = storeys.iter().map(|p| p.kinds.len()).sum();
    if !(ROOM_RANGE.0..=ROOM_RANGE.1).contains(&rooms) {
        return None;
    }
    Some(Layout {
        outer,
        ceiling_height,
        storey_height,
        stair_band,
        flights,
        storeys,
    })
}

fn storey_plan(
    rng: &mut SimRng,
    storey: usize,
    n_storeys: usize,
    outer: &Rect,
    region: &Rect,
    has_hall: bool,
) -> Option<StoreyPlan> {
    let k = ((region.area() / rng.range(11.0, 17.0)).round() as usize).clamp(2, 7);
    let mut cells = Vec::new();
    let mut segments = Vec::new();
    floorplan::subdivide(rng, *region, k, &mut cells, &mut segments);
    // The top storey is often smaller: a cell away from the hall is left out (a roof below).
    // Only the top one, so no storey overhangs a cell the one below lacks.
    if storey > 0 && storey + 1 == n_storeys && cells.len() >= 3 && rng.chance(0.35) {
        let far: Vec<usize> = (0..cells.len())
            .filter(|&c| cells[c].min.y > region.min.y + 1e-6)
            .collect();
        if let Some(&c) = rng.pick(&far) {
            cells.remove(c);
        }
    }
    let mut hall = None;
    if has_hall {
        hall = Some(cells.len());
        cells.push(Rect::new(
            outer.min.x,
            outer.min.y,
            outer.max.x,
            region.min.y,
        ));
    }
    let kinds_of_cells = assign_kinds(rng, &cells, hall, storey, n_storeys);
    let mut plan = StoreyPlan {
        room_of_cell: (0..cells.len()).collect(),
        kinds: kinds_of_cells,
        cells,
        open: Vec::new(),
        doors: Vec::new(),
        hall,
    };
    carve_closets(rng, &mut plan);
    open_up(rng, &mut plan);
    plan.doors = doorways(rng, &plan)?;
    Some(plan)
}

/// Kinds by size and storey: with more than one storey the ground floor holds the day rooms
/// (living, kitchen, dining, a WC; now and then an office or a bedroom) and the upper ones
/// mostly bedrooms and bathrooms (now and then an office or a family room).
fn assign_kinds(
    rng: &mut SimRng,
    cells: &[Rect],
    hall: Option<usize>,
    storey: usize,
    n_storeys: usize,
) -> Vec<RoomKind> {
    let mut kinds = vec![RoomKind::Corridor; cells.len()];
    let mut order: Vec<usize> = (0..cells.len()).filter(|i| Some(*i) != hall).collect();
    order.sort_by(|&a, &b| cells[b].area().total_cmp(&cells[a].area()).then(a.cmp(&b)));
    let n = order.len();
    let (first, pool): (Vec<RoomKind>, &[(RoomKind, f64)]) = if n_storeys == 1 {
        (
            vec![RoomKind::LivingRoom, RoomKind::Bedroom, RoomKind::Kitchen],
            &[
                (RoomKind::Bedroom, 3.0),
                (RoomKind::DiningRoom, 2.0),
                (RoomKind::Office, 2.0),
                (RoomKind::Bathroom, 1.0),
            ],
        )
    } else if storey == 0 {
        (
            vec![RoomKind::LivingRoom, RoomKind::Kitchen],
            &[
                (RoomKind::DiningRoom, 2.5),
                (RoomKind::Office, 1.5),
                (RoomKind::Bedroom, 1.0),
            ],
        )
    } else {
        (
            vec![RoomKind::Bedroom],
            &[
                (RoomKind::Bedroom, 3.0),
                (RoomKind::Office, 1.2),
                (RoomKind::Bathroom, 0.8),
                (RoomKind::LivingRoom, 0.6),
            ],
        )
    };
    if n == 0 {
        return kinds;
    }
    // The smallest room is a bathroom (a WC downstairs); the rest by size.
    kinds[order[n - 1]] = RoomKind::Bathroom;
    for (slot, &cell) in order[..n - 1].iter().enumerate() {
        kinds[cell] = match first.get(slot) {
            Some(k) => *k,
            None => {
                let total: f64 = pool.iter().map(|p| p.1).sum();
                let mut x = rng.range(0.0, total);
                let mut pick = pool[0].0;
                for (k, wgt) in pool {
                    if x < *wgt {
                        pick = *k;
                        break;
                    }
                    x -= wgt;
                }
                pick
            }
        };
    }
    kinds
}

/// A walk-in closet carved out of a corner of some bedrooms: the closet is a room of its own
/// and the rest of the strip stays with the bedroom, which becomes L-shaped.
fn carve_closets(rng: &mut SimRng, plan: &mut StoreyPlan) {
    let bedrooms: Vec<usize> = (0..plan.cells.len())
        .filter(|&c| plan.kinds[plan.room_of_cell[c]] == RoomKind::Bedroom)
        .collect();
    for cell in bedrooms {
        let r = plan.cells[cell];
        if r.area() < 11.0 || r.w().min(r.h()) < 3.0 || !rng.chance(0.5) {
            continue;
        }
        let depth = snap(rng.range(0.9, 1.2));
        let along_x = rng.chance(0.5); // the strip runs along X (cut off the south or north)
        let side_len = if along_x { r.w() } else { r.h() };
        let len = snap(rng.range(1.2, 1.8).min(side_len - 1.3));
        if len < 1.2 {
            continue;
        }
        let far_side = rng.chance(0.5);
        let at_end = rng.chance(0.5);
        let (strip, main) = if along_x {
            if far_side {
                (
                    Rect::new(r.min.x, r.max.y - depth, r.max.x, r.max.y),
                    Rect::new(r.min.x, r.min.y, r.max.x, r.max.y - depth),
                )
            } else {
                (
                    Rect::new(r.min.x, r.min.y, r.max.x, r.min.y + depth),
                    Rect::new(r.min.x, r.min.y + depth, r.max.x, r.max.y),
                )
            }
        } else if far_side {
            (
                Rect::new(r.max.x - depth, r.min.y, r.max.x, r.max.y),
                Rect::new(r.min.x, r.min.y, r.max.x - depth, r.max.y),
            )
        } else {
            (
                Rect::new(r.min.x, r.min.y, r.min.x + depth, r.max.y),
                Rect::new(r.min.x + depth, r.min.y, r.max.x, r.max.y),
            )
        };
        let (closet, rest) = if along_x {
            if at_end {
                (
                    Rect::new(strip.max.x - len, strip.min.y, strip.max.x, strip.max.y),
                    Rect::new(strip.min.x, strip.min.y, strip.max.x - len, strip.max.y),
                )
            } else {
                (
                    Rect::new(strip.min.x, strip.min.y, strip.min.x + len, strip.max.y),
                    Rect::new(strip.min.x + len, strip.min.y, strip.max.x, strip.max.y),
                )
            }
        } else if at_end {
            (
                Rect::new(strip.min.x, strip.max.y - len, strip.max.x, strip.max.y),
                Rect::new(strip.min.x, strip.min.y, strip.max.x, strip.max.y - len),
            )
        } else {
            (
                Rect::new(strip.min.x, strip.min.y, strip.max.x, strip.min.y + len),
                Rect::new(strip.min.x, strip.min.y + len, strip.max.x, strip.max.y),
            )
        };
        let room = plan.room_of_cell[cell];
        plan.cells[cell] = main;
        let rest_cell = plan.cells.len();
        plan.cells.push(rest);
        plan.room_of_cell.push(room);
        plan.open.push((cell.min(rest_cell), cell.max(rest_cell)));
        plan.cells.push(closet);
        plan.room_of_cell.push(plan.kinds.len());
        plan.kinds.push(RoomKind::Closet);
    }
}

/// Open plans (no wall between living room, kitchen and dining room, sometimes the hall) and
/// L-shaped rooms (two cells of one room).
fn open_up(rng: &mut SimRng, plan: &mut StoreyPlan) {
    let day = |k: RoomKind| {
        matches!(
            k,
            RoomKind::LivingRoom | RoomKind::Kitchen | RoomKind::DiningRoom
        )
    };
    for s in floorplan::shared_walls(&plan.cells) {
        if s.hi - s.lo < 1.8 {
            continue;
        }
        let (ra, rb) = (plan.room_of_cell[s.a], plan.room_of_cell[s.b]);
        if ra == rb {
            continue;
        }
        let (ka, kb) = (plan.kinds[ra], plan.kinds[rb]);
        let hall = plan.hall == Some(s.a) || plan.hall == Some(s.b);
        let open = if day(ka) && day(kb) {
            rng.chance(0.6)
        } else if hall && (day(ka) || day(kb)) {
            rng.chance(0.25)
        } else {
            false
        };
        if open {
            plan.open.push((s.a.min(s.b), s.a.max(s.b)));
            continue;
        }
        // Two rooms of a kind that sprawls join into one L-shaped room (when the shared wall
        // is shorter than either cell's side, the union is no rectangle).
        let sprawls = matches!(
            ka,
            RoomKind::LivingRoom | RoomKind::Office | RoomKind::Bedroom
        );
        let side = |c: usize| {
            if s.vertical {
                plan.cells[c].h()
            } else {
                plan.cells[c].w()
            }
        };
        let l_shaped = s.hi - s.lo < side(s.a) - 0.5 || s.hi - s.lo < side(s.b) - 0.5;
        if sprawls && ka == kb && !hall && l_shaped && rng.chance(0.3) {
            // Room rb's cells join ra; the room list keeps its indices (rb is left empty and
            // dropped below).
            for r in plan.room_of_cell.iter_mut() {
                if *r == rb {
                    *r = ra;
                }
            }
            plan.open.push((s.a.min(s.b), s.a.max(s.b)));
        }
    }
    // Drop rooms that lost all their cells, renumbering the rest.
    let mut new_index = vec![usize::MAX; plan.kinds.len()];
    let mut kinds = Vec::new();
    for (r, kind) in plan.kinds.iter().enumerate() {
        if plan.room_of_cell.contains(&r) {
            new_index[r] = kinds.len();
            kinds.push(*kind);
        }
    }
    for r in plan.room_of_cell.iter_mut() {
        *r = new_index[*r];
    }
    plan.kinds = kinds;
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// Doorways between rooms along a random spanning tree (bathrooms and closets preferably
/// leaves, the hall and living room hubs) plus a few extra doors; widths vary by what they
/// join (0.8-1.4 m). `None` when the rooms cannot all be reached.
fn doorways(rng: &mut SimRng, plan: &StoreyPlan) -> Option<Vec<Doorway>> {
    let half = WALL_THICKNESS / 2.0;
    let n_rooms = plan.kinds.len();
    let mut parent: Vec<usize> = (0..n_rooms).collect();
    for &(a, b) in &plan.open {
        let (ra, rb) = (
            find(&mut parent, plan.room_of_cell[a]),
            find(&mut parent, plan.room_of_cell[b]),
        );
        parent[ra] = rb;
    }
    let kind_of = |c: usize| plan.kinds[plan.room_of_cell[c]];
    let leafy = |c: usize| matches!(kind_of(c), RoomKind::Bathroom | RoomKind::Closet);
    let hub = |c: usize| {
        plan.hall == Some(c) || matches!(kind_of(c), RoomKind::Corridor | RoomKind::LivingRoom)
    };
    let mut edges: Vec<(f64, floorplan::Shared)> = floorplan::shared_walls(&plan.cells)
        .into_iter()
        .filter(|s| plan.room_of_cell[s.a] != plan.room_of_cell[s.b] && !plan.is_open(s.a, s.b))
        .filter(|s| s.hi - s.lo - 2.0 * (half + JAMB) >= 0.8)
        .map(|s| {
            let w = rng.unit() + if leafy(s.a) || leafy(s.b) { 1.0 } else { 0.0 }
                - if hub(s.a) || hub(s.b) { 0.6 } else { 0.0 };
            (w, s)
        })
        .collect();
    edges.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut doors = Vec::new();
    for (_, s) in &edges {
        let (ra, rb) = (
            find(&mut parent, plan.room_of_cell[s.a]),
            find(&mut parent, plan.room_of_cell[s.b]),
        );
        if ra == rb {
            // A second door between rooms already joined, now and then (never into a bathroom
            // or closet).
            if leafy(s.a) || leafy(s.b) || !rng.chance(0.15) {
                continue;
            }
        }
        let closet = kind_of(s.a) == RoomKind::Closet || kind_of(s.b) == RoomKind::Closet;
        // Narrowest 0.8 m: habitat's navmesh erodes about 0.22 m from each jamb, and a door
        // must leave the agent a passage its 30° turns and 0.25 m steps can thread.
        let (lo_w, hi_w): (f64, f64) = if closet {
            (0.8, 0.9)
        } else if hub(s.a) || hub(s.b) {
            (0.9, 1.4)
        } else {
            (0.9, 1.1)
        };
        let room_for = s.hi - s.lo - 2.0 * (half + JAMB);
        if room_for < lo_w {
            continue;
        }
        // Joined only once the door is sure to be built.
        parent[ra] = rb;
        let width = ((rng.range(lo_w, hi_w.min(room_for)) * 100.0).floor() / 100.0).max(lo_w);
        let c_lo = s.lo + half + JAMB + width / 2.0;
        let c_hi = s.hi - half - JAMB - width / 2.0;
        let t = match rng.below(3) {
            0 => 0.0,
            1 => 1.0,
            _ => rng.unit(),
        };
        let along = ((c_lo + t * (c_hi - c_lo).max(0.0)) * 100.0).round() / 100.0;
        let along = along.clamp(c_lo, c_hi.max(c_lo));
        let center = if s.vertical {
            Point2::new(s.coord, along)
        } else {
            Point2::new(along, s.coord)
        };
        doors.push(Doorway {
            rooms: [s.a.min(s.b), s.a.max(s.b)],
            center,
            width,
            normal_along_x: s.vertical,
        });
    }
    let roots = (0..n_rooms).filter(|&r| find(&mut parent, r) == r).count();
    (roots == 1).then_some(doors)
}
