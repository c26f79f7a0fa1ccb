//! Prints what the agent decides at each step of one episode (a debugging aid).
//! `cargo run --release --example debug_episode -- SPLIT EPISODE [METHOD] [default]`
//! (`STOREYS=multi` runs the agent on every storey; each line then names the storey and any
//! stair event; `STAIR_CHOICE=when_explored` or `as_frontier` sets `[agent] stair_choice`)
//! (`default` runs the built-in default perception instead of the privileged oracle; every
//! detection is then printed with what its pixels really show). `DUMP_STEP=N` also prints the
//! map around the agent at step N (`DUMP_RADIUS` cells, 40 by default): `A` agent, `F` frontier
//! or target point, `#` obstacle, `o` not traversible
//! for the planner, `.` explored free, blank unknown. With `STOREYS=multi`, `HEIGHT_DUMP=N`
//! prints the storey's stair height map around the agent at step N and the flights it finds
//! (legend in the code), and every stair event lists the storey's known flights.

use gamap::agent::{Agent, StepTrace};
use gamap::config::Config;
use gamap::eval::runner::{StepObserver, run_episode};
use gamap::observation::Observation;
use gamap::sim::env::Privileged;
use gamap::sim::episode::load_split;

struct Printer;

/// The camera's mounting height (the episodes here run with the default body).
fn agent_camera_height(_agent: &Agent) -> f64 {
    Config::default().sim.camera_height
}

impl StepObserver for Printer {
    fn on_step(&mut self, _o: &Observation, t: &StepTrace, agent: &Agent, truth: &Privileged<'_>) {
        let reachable = t
            .frontiers
            .iter()
            .filter(|f| f.distance_m.is_finite())
            .count();
        let explored = agent.maps().explored().iter().filter(|e| **e).count();
        println!(
            "{:>3} s{}{:?} stairs={} foot={:.3} true_floor={:.3}{} {:.2}ms {:.2}ms {:.2}ms {:?} {:?} pose=({:.2},{:.2},{:.0}°) frontiers={} reachable={} chosen={:?} plan={:?} explored_cells={} d_goal={:.2} collided={}",
            t.step,
            t.storey,
            agent.storey_floors(),
            agent.known_stairs().len(),
            _o.world_from_camera.translation.vector.z - agent_camera_height(agent),
            truth.floor_z().unwrap_or(f64::NAN),
            t.stair.map(|e| format!(" {e:?}")).unwrap_or_default(),
            t.timings.perception_s * 1e3,
            t.timings.mapping_s * 1e3,
            t.timings.decision_s * 1e3,
            t.mode,
            t.action,
            t.pose.x,
            t.pose.y,
            t.pose.yaw.to_degrees(),
            t.frontiers.len(),
            reachable,
            t.chosen_frontier
                .map(|i| (t.frontiers[i].value, t.frontiers[i].distance_m)),
            t.plan.as_ref().map(|p| p.status),
            explored,
            truth.distance_to_goal().unwrap_or(f64::NAN),
            t.collided
        );
        if std::env::var("DUMP_STEP")
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
            == Some(t.step)
        {
            let maps = agent.maps();
            let g = maps.grid();
            let a = g.world_to_cell(t.pose.position()).unwrap();
            let mut fr = std::collections::HashSet::new();
            for f in &t.frontiers {
                for c in &f.frontier.cells {
                    fr.insert((c.row, c.col));
                }
            }
            for p in &t.target_points {
                if let Some(c) = g.world_to_cell(*p) {
                    fr.insert((c.row, c.col));
                }
            }
            let r: i64 = std::env::var("DUMP_RADIUS")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(40);
            for dr in (-r..=r).rev() {
                let mut line = String::new();
                for dc in -r..=r {
                    let (rr, cc) = (a.row as i64 + dr, a.col as i64 + dc);
                    if rr < 0 || cc < 0 || rr >= g.rows as i64 || cc >= g.cols as i64 {
                        line.push('~');
                        continue;
                    }
                    let (rr, cc) = (rr as usize, cc as usize);
                    let i = rr * g.cols + cc;
                    let tr = agent.planner().traversible();
                    let blocked = tr.len() == g.len() && !tr[i];
                    line.push(if (rr, cc) == (a.row, a.col) {
                        'A'
                    } else if fr.contains(&(rr, cc)) {
                        'F'
                    } else if maps.obstacles()[i] {
                        '#'
                    } else if blocked {
                        'o'
                    } else if maps.explored()[i] {
                        '.'
                    } else {
                        ' '
                    });
                }
                println!("{line}");
            }
        }
        for (k, s) in agent.known_stairs().iter().enumerate() {
            if s.target_beyond {
                println!(
                    "    the target was seen beyond stair {k} ({:?})",
                    s.direction
                );
            }
        }
        if t.stair.is_some() {
            for s in agent.known_stairs() {
                println!(
                    "    stair {:?} foot ({:.2}, {:.2}) exit ({:.2}, {:.2}) rise {:.2} to {:?} refused {}",
                    s.direction, s.foot.x, s.foot.y, s.exit.x, s.exit.y, s.rise_m, s.to, s.refused
                );
            }
        }
        if std::env::var("HEIGHT_DUMP")
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
            == Some(t.step)
            && let Some(hm) = agent.height_map()
        {
            // The storey's height map around the agent: `A` agent, `_` floor, `H` a hole (seen
            // through, never floor), `d` seen through once or twice, `#` a cell spanning more
            // than two risers, a digit the lowest point's height in 0.2 m (`-` below the floor),
            // blank unseen.
            println!("    height map's stairs: {:?}", hm.stairs());
            let g = hm.grid();
            let a = g.world_to_cell(t.pose.position()).unwrap();
            let r: i64 = 15;
            for dr in (-r..=r).rev() {
                let mut line = String::new();
                for dc in -r..=r {
                    let (rr, cc) = (a.row as i64 + dr, a.col as i64 + dc);
                    if !g.contains_signed(rr, cc) {
                        line.push('~');
                        continue;
                    }
                    let cell = gamap::mapping::Cell::new(rr as usize, cc as usize);
                    let (drop, _) = hm.seen_through(cell);
                    let range = hm.range_at(cell);
                    let floor = range.is_some_and(|(lo, _)| lo.abs() <= 0.1);
                    line.push(if cell == a {
                        'A'
                    } else if drop >= 3 && !floor {
                        'H'
                    } else if let Some((lo, hi)) = range {
                        if hi - lo > 0.45 {
                            '#'
                        } else if floor {
                            '_'
                        } else if lo < 0.0 {
                            '-'
                        } else {
                            char::from_digit(((lo / 0.2) as u32).min(9), 10).unwrap_or('9')
                        }
                    } else if drop > 0 {
                        'd'
                    } else {
                        ' '
                    });
                }
                println!("{line}");
            }
        }
        if let Some(d) = &t.detection {
            // What the detected pixels show, by category (privileged: this is a debugging aid).
            let mask = truth.instance_mask();
            let categories = truth.frame_truth().categories;
            let mut counts = std::collections::BTreeMap::<String, usize>::new();
            for &i in &d.pixels {
                let id = mask[i as usize];
                let name = match categories.get(usize::from(id)).copied().flatten() {
                    Some(category) => format!("{category:?}"),
                    None => "structure".to_string(),
                };
                *counts.entry(name).or_default() += 1;
            }
            let mut counts: Vec<_> = counts.into_iter().collect();
            counts.sort_by_key(|c| std::cmp::Reverse(c.1));
            counts.truncate(3);
            let zs: Vec<f64> = d
                .pixels
                .iter()
                .filter_map(|&i| _o.world_point(i as usize).map(|p| p.z))
                .collect();
            let (lo, hi) = zs
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &z| {
                    (a.min(z), b.max(z))
                });
            println!(
                "    detection heights {lo:.2}..{hi:.2} m, storey floors {:?}",
                agent.storey_floors()
            );
            println!(
                "    detection: {} px, confidence {:.3}, shows {counts:?}, target points {}",
                d.pixels.len(),
                d.confidence,
                t.target_points.len()
            );
        }
    }
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let set = load_split(&args[1])?;
    let episode = set.episode(&args[2])?;
    let mut config = if args.get(4).is_some_and(|a| a == "default") {
        Config::default()
    } else {
        Config::privileged_oracle()
    };
    if let Some(m) = args.get(3) {
        config.policy.method = m.parse().map_err(anyhow::Error::msg)?;
    }
    if std::env::var("STOREYS").is_ok_and(|s| s == "multi") {
        config.agent.storeys = gamap::config::StoreyMode::Multi;
    }
    if let Ok(choice) = std::env::var("STAIR_CHOICE") {
        config.agent.stair_choice = choice.parse().map_err(anyhow::Error::msg)?;
    }
    if let Some(seed) = gamap::sim::house::storeyed::storeyed_seed(&episode.scene_id) {
        let house = gamap::sim::house::storeyed::generate_storeyed_house(seed);
        let floors: Vec<f64> = house.storeys.iter().map(|s| s.floor_z).collect();
        println!("the house's storey floors (privileged): {floors:?}");
    }
    let run = run_episode(&config, &set, episode, Some(&mut Printer))?;
    println!("{:?}", run.record);
    Ok(())
}
