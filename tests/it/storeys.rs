//! The agent on every storey (`[agent] storeys = "multi"`) in generated two-storey houses: it
//! takes the stairs, maps the storey it climbs to apart from the one below, and finds a goal
//! there that the one-storey agent cannot reach; on the built-in one-storey houses it acts
//! exactly as the one-storey agent.

use gamap::agent::{Agent, Mode, StairEvent, StairReason, StepTrace};
use gamap::config::{Config, Method, StairChoice, StoreyMode};
use gamap::eval::runner::{StepObserver, run_episode};
use gamap::mapping::StairDirection;
use gamap::observation::{Action, Observation};
use gamap::sim::env::Privileged;
use gamap::sim::episode::{goal_key, habitat_to_world, load_split};
use gamap::sim::house::storeyed::{generate_storeyed_house, storeyed_seed};

/// Per step: the agent's storey, the true floor height under it, its stair event and mode;
/// the explored cells of each storey's maps whenever the storey changes.
#[derive(Default)]
struct Storeys {
    steps: Vec<(usize, f64, Option<StairEvent>, Mode)>,
    floors: Vec<f64>,
    /// (step, storey left, its explored cells, storey entered, its explored cells).
    changes: Vec<(usize, usize, usize, usize, usize)>,
    explored_at_end: Vec<usize>,
    actions: Vec<Action>,
    /// Per step: storeys with a map.
    storeys_known: Vec<usize>,
    /// At each stair taken: the step, whether a frontier of the storey was reachable, why.
    taken: Vec<(usize, bool, StairReason)>,
}

fn explored(agent: &Agent, storey: usize) -> usize {
    agent
        .storey_maps(storey)
        .map_or(0, |m| m.explored().iter().filter(|&&e| e).count())
}

impl StepObserver for Storeys {
    fn on_step(&mut self, _o: &Observation, t: &StepTrace, agent: &Agent, truth: &Privileged<'_>) {
        let previous = self.steps.last().map(|s| s.0);
        if let Some(left) = previous.filter(|&p| p != t.storey) {
            self.changes.push((
                t.step,
                left,
                explored(agent, left),
                t.storey,
                explored(agent, t.storey),
            ));
        }
        self.steps
            .push((t.storey, truth.floor_z().unwrap(), t.stair, t.mode));
        self.actions.push(t.action);
        self.storeys_known
            .push((0..4).filter(|&k| agent.storey_maps(k).is_some()).count());
        if let Some(StairEvent::Taken { because, .. }) = t.stair {
            let reachable = t.frontiers.iter().any(|f| f.distance_m.is_finite());
            self.taken.push((t.step, reachable, because));
        }
        self.floors = agent.storey_floors();
        self.explored_at_end = (0..self.floors.len()).map(|s| explored(agent, s)).collect();
    }
}

fn oracle(method: Method, storeys: StoreyMode) -> Config {
    let mut config = Config::privileged_oracle();
    config.policy.method = method;
    config.agent.storeys = storeys;
    config
}

#[test]
fn a_goal_on_another_storey_is_found_by_taking_the_stairs_and_that_storey_has_its_own_map() {
    let set = load_split("hm3d-like-val-mini").unwrap();
    // Every goal a storey above the start, and every goal a storey below it.
    for (id, up) in [("s20001-2", true), ("s20000-0", false)] {
        let episode = set.episode(id).unwrap();
        let start = habitat_to_world(episode.start_position).z;
        for g in &set.goals_by_category[&goal_key(&episode.scene_id, &episode.object_category)] {
            for v in &g.view_points {
                let z = habitat_to_world(v.agent_state.position).z;
                assert!(if up { z > start + 2.0 } else { z < start - 2.0 }, "{id}");
            }
        }
        let mut seen = Storeys::default();
        let multi = run_episode(
            &oracle(Method::NearestFrontier, StoreyMode::Multi),
            &set,
            episode,
            Some(&mut seen),
        )
        .unwrap();
        assert!(
            multi.record.metrics.success,
            "{id}: {:?}",
            multi.record.metrics
        );
        // It took a stair (up or down as the goal lies) and followed it.
        let direction = if up {
            StairDirection::Up
        } else {
            StairDirection::Down
        };
        assert!(
            seen.steps.iter().any(
                |s| matches!(s.2, Some(StairEvent::Taken { direction: d, .. }) if d == direction)
            ),
            "{id}"
        );
        assert!(seen.steps.iter().any(|s| s.3 == Mode::Stair), "{id}");
        let entered = seen
            .steps
            .iter()
            .position(|s| {
                s.2 == Some(StairEvent::Entered {
                    storey: 1,
                    is_new: true,
                })
            })
            .expect("the agent entered a second storey");
        assert!(seen.steps[entered..].iter().all(|s| s.0 == 1), "{id}");
        // Both floors, from its own sensing, are the house's (the generator's storeys), which
        // the simulator's navmesh heights are not (they lie 0.1–0.25 m above them).
        let house = generate_storeyed_house(storeyed_seed(&episode.scene_id).unwrap());
        for (k, floor) in seen.floors.iter().enumerate() {
            assert!(
                house
                    .storeys
                    .iter()
                    .any(|s| (s.floor_z - floor).abs() < 0.03),
                "{id}: storey {k} at {floor}, the house's floors are {:?}",
                house.storeys.iter().map(|s| s.floor_z).collect::<Vec<_>>()
            );
        }
        assert!(
            (seen.floors[1] - seen.floors[0]).abs() > 2.0,
            "{id}: {:?}",
            seen.floors
        );
        // The new storey's map starts empty and fills; the one left is kept as it was.
        let &(_, left, left_explored, to, to_explored) = seen.changes.first().unwrap();
        assert_eq!((left, to), (0, 1), "{id}");
        assert!(
            seen.storeys_known[..entered].iter().all(|&k| k == 1),
            "{id}: a second storey's map existed before the agent entered it"
        );
        assert!(to_explored > 0, "{id}");
        assert_eq!(
            seen.explored_at_end[0], left_explored,
            "{id}: the map left changed"
        );
        assert!(
            seen.explored_at_end[1] > 1000,
            "{id}: {:?}",
            seen.explored_at_end
        );
        // STOP came on the goal's storey.
        assert_eq!(seen.steps.last().unwrap().0, 1, "{id}");

        // The one-storey agent does not reach it.
        let single = run_episode(
            &oracle(Method::NearestFrontier, StoreyMode::Single),
            &set,
            episode,
            None,
        )
        .unwrap();
        assert!(
            !single.record.metrics.success,
            "{id}: {:?}",
            single.record.metrics
        );
    }
}

#[test]
fn a_stair_to_a_storey_not_visited_is_weighed_as_a_frontier_and_sooner_taken() {
    // s20001-2's bed is a storey up. Weighed as a frontier (the default), the flight is taken
    // while the ground floor still has reachable frontiers, once it is the nearest place left
    // to explore (path to its foot plus its length); with `when_explored` only once nothing
    // reachable is left there. Measured: taken at step 109 against 221, the bed found in 172
    // steps against 334.
    let set = load_split("hm3d-like-val-mini").unwrap();
    let episode = set.episode("s20001-2").unwrap();
    let mut taken = Vec::new();
    for choice in [StairChoice::AsFrontier, StairChoice::WhenExplored] {
        let mut config = oracle(Method::NearestFrontier, StoreyMode::Multi);
        config.agent.stair_choice = choice;
        let mut seen = Storeys::default();
        let run = run_episode(&config, &set, episode, Some(&mut seen)).unwrap();
        assert!(run.record.metrics.success, "{choice:?}");
        taken.push((seen.taken[0], run.record.metrics.steps));
    }
    let [
        (as_frontier, frontier_steps),
        (when_explored, explored_steps),
    ] = taken[..]
    else {
        unreachable!()
    };
    assert!(
        as_frontier.1,
        "taken with no frontier left: {as_frontier:?}"
    );
    assert!(
        !when_explored.1,
        "taken with a frontier left: {when_explored:?}"
    );
    assert_eq!(as_frontier.2, StairReason::AsFrontier);
    assert_eq!(when_explored.2, StairReason::StoreyExplored);
    assert!(as_frontier.0 < when_explored.0);
    assert!(frontier_steps < explored_steps);
    // The default is the frontier rule, and configs at it keep their hash (the committed
    // records of `multi` name it).
    assert_eq!(
        Config::default().agent.stair_choice,
        StairChoice::AsFrontier
    );
    assert_eq!(
        oracle(Method::NearestFrontier, StoreyMode::Multi).hash(),
        "a09ec36aa65909c4"
    );
}

#[test]
fn a_target_seen_up_a_stairwell_sends_the_agent_up_that_flight() {
    // hm3d-like-calib's s21029-0: a plant stands on the ground floor and one upstairs, seen up
    // the well from the ground floor at step 127 (measured) while frontiers were left there.
    // The flight is taken for it, and the plant upstairs is the one found (without the rule,
    // nearest-frontier found the ground floor's at step 179).
    let set = load_split("hm3d-like-calib").unwrap();
    let episode = set.episode("s21029-0").unwrap();
    let mut seen = Storeys::default();
    let run = run_episode(
        &oracle(Method::NearestFrontier, StoreyMode::Multi),
        &set,
        episode,
        Some(&mut seen),
    )
    .unwrap();
    assert!(run.record.metrics.success, "{:?}", run.record.metrics);
    let (step, _, because) = seen.taken[0];
    assert_eq!(because, StairReason::TargetSeen, "{:?}", seen.taken);
    // Taken from exploring on the ground floor, before its frontiers were weighed.
    assert_eq!(seen.steps[step].0, 0);
    assert_eq!(seen.steps[step - 1].3, Mode::Explore);
    // Up, and the episode ends there.
    assert_eq!(seen.steps.last().unwrap().0, 1);
    assert!(seen.floors[1] - seen.floors[0] > 2.0, "{:?}", seen.floors);
}

#[test]
fn on_one_storey_multi_gives_exactly_the_one_storey_records() {
    let set = load_split("val-mini").unwrap();
    for (method, id) in [
        (Method::Gamap, "1004-0"),
        (Method::NearestFrontier, "1001-1"),
    ] {
        let episode = set.episode(id).unwrap();
        let mut one = Storeys::default();
        let single = run_episode(
            &oracle(method, StoreyMode::Single),
            &set,
            episode,
            Some(&mut one),
        )
        .unwrap()
        .record;
        let mut seen = Storeys::default();
        let multi = run_episode(
            &oracle(method, StoreyMode::Multi),
            &set,
            episode,
            Some(&mut seen),
        )
        .unwrap()
        .record;
        assert_eq!(single.metrics, multi.metrics, "{id}");
        assert_eq!(one.actions, seen.actions, "{id}");
        assert!(seen.steps.iter().all(|s| s.0 == 0 && s.2.is_none()));
    }
}

/// Runs `hm3d-like-val`'s episode `id`, which starts on a flight (more than half a metre from
/// every floor of its house: checked), with nearest-frontier, oracle, `multi`. Returns the
/// house's floor heights, the run and what was seen.
fn run_flight_start(id: &str) -> (Vec<f64>, gamap::eval::runner::EpisodeRun, Storeys) {
    let set = load_split("hm3d-like-val").unwrap();
    let episode = set.episode(id).unwrap();
    let house = generate_storeyed_house(storeyed_seed(&episode.scene_id).unwrap());
    let floors: Vec<f64> = house.storeys.iter().map(|s| s.floor_z).collect();
    let start = habitat_to_world(episode.start_position).z;
    assert!(
        floors.iter().all(|f| (start - f).abs() > 0.5),
        "{id} starts at {start}, the floors are {floors:?}"
    );
    let mut seen = Storeys::default();
    let run = run_episode(
        &oracle(Method::NearestFrontier, StoreyMode::Multi),
        &set,
        episode,
        Some(&mut seen),
    )
    .unwrap();
    (floors, run, seen)
}

#[test]
fn an_episode_started_on_a_flight_takes_the_floor_it_walks_onto_as_its_storey() {
    // HM3D v1 draws starts anywhere navigable: s20003-3 starts halfway up a flight, its toilet
    // on the floor below. The one-storey floor band of the start height left the toilet out.
    let (floors, run, seen) = run_flight_start("s20003-3");
    assert!(run.record.metrics.success, "{:?}", run.record.metrics);
    assert_eq!(seen.floors.len(), 1, "{:?}", seen.floors);
    assert!(
        floors.iter().any(|f| (f - seen.floors[0]).abs() < 0.03),
        "the start's storey at {:?}, the house's floors are {floors:?}",
        seen.floors
    );
}

#[test]
fn a_start_on_a_flight_with_no_floor_in_view_walks_off_it() {
    // s20002-1 starts 1.98 m up a flight (0.8 m below its head) between the walls of its hall: from there neither a
    // tread nor a floor is in view (the treads fall away more steeply than the camera looks
    // down), so its maps hold nothing reachable. The agent walks off the most open way it saw
    // while looking around, takes the floor it settles on as the start's storey, and finds
    // the tv there; without it, it gave up on the spot (41 steps, 0.07 m).
    let (floors, run, seen) = run_flight_start("s20002-1");
    assert!(run.record.metrics.success, "{:?}", run.record.metrics);
    // One storey, the ground floor's (the start's floor is set from the level surfaces seen
    // at the flight's foot, within a riser and a half of it).
    assert_eq!(seen.floors.len(), 1, "{:?}", seen.floors);
    assert!(
        seen.floors[0].abs() < 0.3,
        "the start's storey at {:?}, the house's floors are {floors:?}",
        seen.floors
    );
    // Off the flight within its first 80 steps (the look around takes 12; the navmesh runs
    // on past the flight's foot 0.3 m above the floor).
    let off = seen
        .steps
        .iter()
        .position(|s| floors.iter().any(|f| (s.1 - f).abs() < 0.35))
        .expect("never on a floor");
    assert!(off < 80, "on a floor only at step {off}");
}

#[test]
fn a_goal_on_another_storey_is_told_from_the_episode_alone() {
    let set = load_split("hm3d-like-val-mini").unwrap();
    // Every goal view point a storey above (s20001-2) or below (s20000-0) the start.
    for id in ["s20001-2", "s20000-0"] {
        assert!(set.goal_on_another_storey(set.episode(id).unwrap()), "{id}");
    }
    // Against the heights themselves: some view point within a metre of the start's height
    // means the goal can be reached on the start's storey.
    let mut away = 0;
    for e in &set.episodes {
        let start = habitat_to_world(e.start_position).z;
        let near = set
            .view_points_3d(e)
            .iter()
            .any(|p| (p.z - start).abs() < 1.0);
        assert_eq!(set.goal_on_another_storey(e), !near, "{}", e.episode_id);
        away += usize::from(!near);
    }
    assert_eq!(away, 11);
    // One-storey houses: never.
    let flat = load_split("val-mini").unwrap();
    assert!(
        flat.episodes
            .iter()
            .all(|e| !flat.goal_on_another_storey(e))
    );
}
