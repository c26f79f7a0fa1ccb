//! The agent end to end on the built-in simulator with privileged (oracle) perception.

use gamap::agent::{Agent, Mode, StepTrace};
use gamap::config::{Config, Method};
use gamap::eval::runner::{StepObserver, run_episode};
use gamap::observation::{Action, Observation};
use gamap::sim::env::Privileged;
use gamap::sim::episode::load_split;

#[derive(Default)]
struct Collect {
    steps: Vec<(Mode, Action, usize, bool, Option<usize>)>,
    ga_max: f32,
    channels: usize,
    privileged: bool,
}

impl StepObserver for Collect {
    fn on_step(&mut self, _o: &Observation, t: &StepTrace, agent: &Agent, _truth: &Privileged<'_>) {
        self.steps.push((
            t.mode,
            t.action,
            t.frontiers.len(),
            t.plan.is_some(),
            t.scores.as_ref().map(|s| s.image.channels),
        ));
        self.ga_max = agent
            .maps()
            .ga_scores()
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(self.ga_max, f32::max);
        self.channels = agent.maps().channels();
        self.privileged = agent.is_privileged();
    }
}

#[test]
fn gamap_finds_the_target_and_replays_identically() {
    let set = load_split("val-mini").unwrap();
    let episode = set.episode("1004-0").unwrap();
    let config = Config::privileged_oracle();
    let mut seen = Collect::default();
    let run = run_episode(&config, &set, episode, Some(&mut seen)).unwrap();
    assert!(run.record.metrics.success, "{:?}", run.record);
    assert!(run.facts.target_ever_visible && run.facts.target_ever_detected);
    // The paper's default: 1 affordance + 3 parts = 4 channels, 3 pyramid levels.
    assert_eq!(seen.channels, 4);
    assert!(seen.steps.iter().all(|s| s.4 == Some(4)));
    assert!(
        seen.privileged,
        "oracle perception must say it is privileged"
    );
    // It looked around first, explored toward frontiers, approached, and stopped once at the end.
    assert!(seen.steps[..12].iter().all(|s| s.0 == Mode::LookAround));
    assert!(
        seen.steps
            .iter()
            .any(|s| s.0 == Mode::Explore && s.2 > 0 && s.3)
    );
    assert!(seen.steps.iter().any(|s| s.0 == Mode::Approach));
    assert_eq!(seen.steps.iter().filter(|s| s.1 == Action::Stop).count(), 1);
    assert_eq!(seen.steps.last().unwrap().1, Action::Stop);
    // Seeing the target's parts put scores on the GAMap.
    assert!(seen.ga_max > 0.3, "{}", seen.ga_max);
    // Same config and seed: the same episode, step for step.
    let again = run_episode(&config, &set, episode, None).unwrap();
    assert!(run.record.same_result(&again.record));
}

#[test]
fn every_method_runs_and_random_never_plans() {
    let set = load_split("val-mini").unwrap();
    let episode = set.episode("1000-1").unwrap();
    for &method in Method::ALL {
        let mut config = Config::privileged_oracle();
        config.policy.method = method;
        config.sim.max_steps = 60;
        let mut seen = Collect::default();
        let run = run_episode(&config, &set, episode, Some(&mut seen)).unwrap();
        assert_eq!(run.record.method, method.name());
        assert!(run.record.metrics.steps <= 60);
        if method == Method::Random {
            assert!(seen.steps.iter().all(|s| s.0 != Mode::Explore || !s.3));
        }
        // Only GAMap scores the attribute channels.
        assert_eq!(
            seen.steps.iter().any(|s| s.4.is_some()),
            method == Method::Gamap
        );
    }
}

/// A scripted detector: on the first frame after the look-around that shows at least 2000
/// pixels 2–3 m away in the image's middle band, it picks their mean floor point as its
/// "target" and reports them; afterwards it reports the pixels whose floor point lies within
/// 0.5 m of that place if `persistent`, and nothing otherwise. It reads only the observation.
struct ScriptedDetector {
    persistent: bool,
    /// Whether its detections pass the confirmation threshold (else they are candidates only).
    strong: bool,
    place: Option<nalgebra::Point2<f64>>,
}

impl gamap::agent::Detector for ScriptedDetector {
    fn name(&self) -> String {
        "scripted".into()
    }

    fn detect(
        &mut self,
        o: &Observation,
        _truth: Option<&gamap::sim::env::FrameTruth<'_>>,
    ) -> Result<Option<gamap::agent::Detection>, gamap::perception::PerceptionError> {
        let w = o.intrinsics.width as usize;
        let pixels: Vec<u32> = match self.place {
            None if o.step >= 12 => (0..o.depth.len())
                .filter(|&i| {
                    let (u, v) = (i % w, i / w);
                    (200..280).contains(&v)
                        && (240..400).contains(&u)
                        && (2.0..3.0).contains(&o.depth[i])
                })
                .map(|i| i as u32)
                .collect(),
            Some(place) if self.persistent => (0..o.depth.len())
                .filter(|&i| {
                    o.world_point(i)
                        .is_some_and(|p| p.z > 0.2 && (p.xy() - place).norm() < 0.5)
                })
                .map(|i| i as u32)
                .collect(),
            _ => Vec::new(),
        };
        if pixels.len() < 2000 {
            return Ok(None);
        }
        if self.place.is_none() {
            let points: Vec<_> = pixels
                .iter()
                .filter_map(|&i| o.world_point(i as usize))
                .collect();
            let n = points.len() as f64;
            let sum = points
                .iter()
                .fold(nalgebra::Vector2::zeros(), |s, p| s + p.xy().coords);
            self.place = Some(nalgebra::Point2::from(sum / n));
        }
        Ok(Some(gamap::agent::Detection {
            strong_pixels: if self.strong {
                pixels.clone()
            } else {
                Vec::new()
            },
            pixels,
            confidence: 1.0,
        }))
    }
}

/// Mode, action and position of each step.
type Steps = Vec<(Mode, Action, nalgebra::Point2<f64>)>;

/// Runs 1004-0 with nearest-frontier exploration under `edit`, the agent detecting with
/// `detector`, for at most `steps` steps; `probe` (a twin of the detector) sees the same frames,
/// so the caller can read back what the agent's detector made of them.
fn drive(
    edit: impl FnOnce(&mut Config),
    detector: Box<dyn gamap::agent::Detector>,
    probe: &mut dyn gamap::agent::Detector,
    steps: usize,
) -> Steps {
    drive_watching(edit, detector, probe, steps, |_, _| {})
}

/// [`drive`], with `watch` called on every step's trace and the agent after it.
fn drive_watching(
    edit: impl FnOnce(&mut Config),
    detector: Box<dyn gamap::agent::Detector>,
    probe: &mut dyn gamap::agent::Detector,
    steps: usize,
    mut watch: impl FnMut(&StepTrace, &Agent),
) -> Steps {
    use gamap::sim::env::Simulator;
    let set = load_split("val-mini").unwrap();
    let episode = set.episode("1004-0").unwrap();
    let mut config = Config::privileged_oracle();
    config.policy.method = Method::NearestFrontier;
    edit(&mut config);
    let mut sim = Simulator::for_scene(&episode.scene_id, config.sim.clone()).unwrap();
    let mut o = sim.reset(&set, episode).unwrap();
    let target = episode.category().unwrap();
    let attributes = gamap::eval::runner::attributes_for(&config, episode).unwrap();
    let mut agent = Agent::with_detector(&config, target, attributes, o.pose, detector).unwrap();
    let mut out = Vec::new();
    for _ in 0..steps {
        probe.detect(&o, None).unwrap();
        // Ground truth reaches only privileged components (the oracle GA scorer), never the
        // test's own detectors.
        let t = agent
            .step(&o, Some(&sim.privileged().frame_truth()))
            .unwrap();
        watch(&t, &agent);
        out.push((t.mode, t.action, o.pose.position()));
        if t.action == Action::Stop {
            break;
        }
        o = sim.step(t.action).unwrap();
    }
    out
}

/// [`drive`] with the scripted detector; returns the steps and the detector's place.
fn run_scripted(persistent: bool, strong: bool, confirm: bool) -> (Steps, nalgebra::Point2<f64>) {
    let detector = ScriptedDetector {
        persistent,
        strong,
        place: None,
    };
    let mut probe = ScriptedDetector {
        persistent: false,
        strong,
        place: None,
    };
    let steps = drive(
        |c| c.detector.confirm_before_stop = confirm,
        Box::new(detector),
        &mut probe,
        150,
    );
    let place = probe.place.expect("the scripted detector found its place");
    (steps, place)
}

#[test]
fn a_detection_that_is_not_seen_again_is_dropped_instead_of_stopped_at() {
    let (steps, place) = run_scripted(false, true, true);
    let first_approach = steps.iter().position(|s| s.0 == Mode::Approach).unwrap();
    assert!(
        steps[first_approach..].iter().any(|s| s.0 == Mode::Explore),
        "the refuted target was never dropped"
    );
    assert!(
        steps.iter().all(|s| s.1 != Action::Stop),
        "stopped at a place detected once: {place:?}"
    );
}

#[test]
fn without_confirmation_the_agent_stops_at_a_single_detection() {
    let (steps, place) = run_scripted(false, true, false);
    let last = steps.last().unwrap();
    assert_eq!(last.1, Action::Stop);
    assert!((last.2 - place).norm() < 1.5, "{:?} vs {place:?}", last.2);
}

#[test]
fn a_detection_seen_again_on_the_way_is_confirmed_and_stopped_at() {
    let (steps, place) = run_scripted(true, true, true);
    let last = steps.last().unwrap();
    assert_eq!(
        last.1,
        Action::Stop,
        "never stopped at the persistent target"
    );
    assert!((last.2 - place).norm() < 1.5, "{:?} vs {place:?}", last.2);
}

#[test]
fn a_candidate_that_never_reaches_the_confirmation_threshold_is_never_stopped_at() {
    let (steps, place) = run_scripted(true, false, true);
    assert!(
        steps.iter().any(|s| s.0 == Mode::Approach),
        "the candidate was not approached"
    );
    assert!(
        steps.iter().all(|s| s.1 != Action::Stop),
        "stopped at a candidate without a strong detection: {place:?}"
    );
}

/// A detector that never fires but scores: 1 where a pixel's floor point lies within 0.5 m of
/// a place (picked like [`ScriptedDetector`]'s, from the first frame after the look-around with
/// enough pixels 2–3 m away), 0 elsewhere.
struct ScoringDetector {
    place: Option<nalgebra::Point2<f64>>,
    scores: Vec<f32>,
}

impl gamap::agent::Detector for ScoringDetector {
    fn name(&self) -> String {
        "scoring".into()
    }

    fn detect(
        &mut self,
        o: &Observation,
        _truth: Option<&gamap::sim::env::FrameTruth<'_>>,
    ) -> Result<Option<gamap::agent::Detection>, gamap::perception::PerceptionError> {
        if self.place.is_none() {
            let mut first = ScriptedDetector {
                persistent: false,
                strong: true,
                place: None,
            };
            first.detect(o, None)?;
            self.place = first.place;
        }
        self.scores = (0..o.depth.len())
            .map(|i| match (self.place, o.world_point(i)) {
                (Some(place), Some(p)) if (p.xy() - place).norm() < 0.5 => 1.0,
                _ => 0.0,
            })
            .collect();
        Ok(None)
    }

    fn last_scores(&self) -> Option<&[f32]> {
        Some(&self.scores)
    }
}

/// [`drive`] with the scoring detector over a 300-step budget.
fn run_scoring(last_resort: bool) -> (Steps, Option<nalgebra::Point2<f64>>) {
    let detector = ScoringDetector {
        place: None,
        scores: Vec::new(),
    };
    let mut probe = ScoringDetector {
        place: None,
        scores: Vec::new(),
    };
    let steps = drive(
        |c| {
            c.sim.max_steps = 300;
            c.detector.last_resort = last_resort;
        },
        Box::new(detector),
        &mut probe,
        300,
    );
    (steps, probe.place)
}

#[test]
fn with_the_budget_nearly_spent_the_agent_heads_for_the_best_scoring_place() {
    let (steps, place) = run_scoring(true);
    let place = place.expect("the scoring detector picked a place");
    // It explored until 85 % of the 300 steps, then headed for the place for good.
    let first_approach = steps.iter().position(|s| s.0 == Mode::Approach).unwrap();
    assert_eq!(first_approach, 255, "the guess was taken early or late");
    assert!(
        steps[first_approach..]
            .iter()
            .all(|s| s.0 == Mode::Approach || s.0 == Mode::Stop)
    );
    // The place is 8.8 m away then: 45 steps bring it more than 3 m closer.
    let from = (steps[first_approach].2 - place).norm();
    let to = (steps.last().unwrap().2 - place).norm();
    assert!(to < from - 3.0, "{from:.2} m -> {to:.2} m");
}

#[test]
fn without_the_last_resort_a_detector_that_never_fires_never_stops() {
    let (steps, _) = run_scoring(false);
    assert!(
        steps
            .iter()
            .all(|s| s.1 != Action::Stop && s.0 != Mode::Approach)
    );
}

/// Never detects anything: the agent explores (and inspects) for its whole budget.
struct BlindDetector;

impl gamap::agent::Detector for BlindDetector {
    fn name(&self) -> String {
        "blind".into()
    }

    fn detect(
        &mut self,
        _o: &Observation,
        _truth: Option<&gamap::sim::env::FrameTruth<'_>>,
    ) -> Result<Option<gamap::agent::Detection>, gamap::perception::PerceptionError> {
        Ok(None)
    }
}

/// What the inspection test watches: per step, the mode, and for inspection steps the goal
/// cell's GA score and nearest view then, the best frontier value, and whether it is new.
#[derive(Debug)]
struct InspectStep {
    mode: Mode,
    goal: Option<nalgebra::Point2<f64>>,
    goal_ga: Option<f32>,
    goal_view_m: Option<f32>,
    best_frontier: Option<f32>,
}

fn run_inspecting(inspect_distance_m: f64) -> Vec<InspectStep> {
    let mut seen = Vec::new();
    let mut agent_views: Vec<(nalgebra::Point2<f64>, f32)> = Vec::new();
    drive_watching(
        |c| {
            c.policy.method = Method::Gamap;
            c.policy.inspect_distance_m = inspect_distance_m;
            c.sim.max_steps = 200;
        },
        Box::new(BlindDetector),
        &mut BlindDetector,
        200,
        |t, agent| {
            let maps = agent.maps();
            let cell = t.goal.and_then(|g| maps.grid().world_to_cell(g));
            seen.push(InspectStep {
                mode: t.mode,
                goal: t.goal,
                goal_ga: cell.and_then(|c| maps.ga_at(c)),
                goal_view_m: cell.and_then(|c| maps.nearest_view_m(c)),
                best_frontier: t.frontiers.iter().filter_map(|f| f.value).reduce(f32::max),
            });
            // Where every earlier inspection goal stands now.
            for (place, view) in agent_views.iter_mut() {
                let c = maps.grid().world_to_cell(*place).unwrap();
                *view = maps.nearest_view_m(c).unwrap();
            }
            if t.mode == Mode::Inspect {
                agent_views.push((t.goal.unwrap(), f32::INFINITY));
            }
        },
    );
    let closest = agent_views
        .iter()
        .map(|v| v.1)
        .fold(f32::INFINITY, f32::min);
    if inspect_distance_m > 0.0 {
        assert!(
            closest <= inspect_distance_m as f32,
            "no inspected place was ever seen from within {inspect_distance_m} m: {closest}"
        );
    }
    seen
}

#[test]
fn gamap_inspects_high_scoring_places_seen_only_from_afar() {
    // Oracle GA scores (high on the target's parts), a detector that never fires.
    let steps = run_inspecting(2.0);
    let inspections: Vec<&InspectStep> = steps.iter().filter(|s| s.mode == Mode::Inspect).collect();
    assert!(!inspections.is_empty(), "never inspected");
    for (i, s) in steps.iter().enumerate() {
        if s.mode != Mode::Inspect {
            continue;
        }
        // Only places never seen from within 2 m are inspected ...
        let view = s.goal_view_m.unwrap();
        assert!(
            view > 2.0,
            "step {i}: inspecting a place seen from {view} m"
        );
        // ... and a new one only when it beats every frontier.
        let new = i == 0 || steps[i - 1].mode != Mode::Inspect || steps[i - 1].goal != s.goal;
        if new && let Some(best) = s.best_frontier {
            let ga = s.goal_ga.unwrap();
            assert!(
                ga > best,
                "step {i}: GA {ga} does not beat the best frontier {best}"
            );
        }
    }
    // Off (the paper's rule), it never inspects.
    assert!(run_inspecting(0.0).iter().all(|s| s.mode != Mode::Inspect));
}

#[test]
fn mode_names_are_their_serialized_names() {
    use Mode::*;
    for mode in [LookAround, Explore, Approach, Verify, Inspect, Stop] {
        let json = serde_json::to_string(&mode).unwrap();
        assert_eq!(json, format!("\"{}\"", mode.name()));
    }
    assert_eq!(Inspect.name(), "inspect");
}

/// Reports, from the first frame after the look-around, the pixels 2–3 m away in the image's
/// middle band plus a few stray near ones (floor pixels under 1.6 m, 5 % as many), as a patch
/// detector's near corner would.
struct StrayNearDetector;

impl gamap::agent::Detector for StrayNearDetector {
    fn name(&self) -> String {
        "stray-near".into()
    }

    fn detect(
        &mut self,
        o: &Observation,
        _truth: Option<&gamap::sim::env::FrameTruth<'_>>,
    ) -> Result<Option<gamap::agent::Detection>, gamap::perception::PerceptionError> {
        if o.step < 12 {
            return Ok(None);
        }
        let w = o.intrinsics.width as usize;
        let central = |i: usize| (240..400).contains(&(i % w));
        let mut pixels: Vec<u32> = (0..o.depth.len())
            .filter(|&i| {
                central(i) && (200..280).contains(&(i / w)) && (2.0..3.0).contains(&o.depth[i])
            })
            .map(|i| i as u32)
            .collect();
        let stray = pixels.len() / 20;
        pixels.extend(
            (0..o.depth.len())
                .filter(|&i| central(i) && (0.5..1.6).contains(&o.depth[i]))
                .take(stray)
                .map(|i| i as u32),
        );
        if pixels.len() < 2000 {
            return Ok(None);
        }
        Ok(Some(gamap::agent::Detection {
            strong_pixels: pixels.clone(),
            pixels,
            confidence: 1.0,
        }))
    }
}

#[test]
fn the_nearest_pixels_of_a_detection_can_be_left_out_of_the_target() {
    // The nearest target point after the first detection, with and without dropping the
    // nearest 10 % of the detection's pixels.
    let nearest = |fraction: f64| {
        let mut first = None;
        drive_watching(
            |c| c.detector.drop_nearest_fraction = fraction,
            Box::new(StrayNearDetector),
            &mut StrayNearDetector,
            80,
            |t, _| {
                if first.is_none() && !t.target_points.is_empty() {
                    let p = t.pose.position();
                    first = t
                        .target_points
                        .iter()
                        .map(|q| (q - p).norm())
                        .reduce(f64::min);
                }
            },
        );
        first.expect("a detection after the look-around")
    };
    let all = nearest(0.0);
    let dropped = nearest(0.1);
    // Kept, the stray floor pixels (under 1.6 m) are the nearest target points; dropped (they
    // are under 5 % of the pixels), the nearest is in the 2–3 m band.
    assert!(all < 1.7, "{all}");
    assert!(dropped > 1.9, "{dropped}");
}

/// A method of the caller's own (farthest frontier first), built where the architecture page
/// says a method is built: a policy plus what it needs. Asking for GA scorers gives it the GA
/// map GAMap has; not asking leaves the map empty, so a new method cannot silently go without.
#[test]
fn a_toy_method_gets_what_its_needs_ask_for() {
    use gamap::agent::detector::PrivilegedOracleDetector;
    use gamap::agent::policy::{Policy, PolicyContext};
    use gamap::config::MethodNeeds;
    use gamap::mapping::Frontier;
    use gamap::sim::env::Simulator;

    struct FarthestFrontier;
    impl Policy for FarthestFrontier {
        fn name(&self) -> &'static str {
            "farthest-frontier"
        }
        fn frontier_values(
            &mut self,
            ctx: &PolicyContext<'_>,
            frontiers: &[Frontier],
        ) -> Vec<Option<f32>> {
            let here = ctx.pose.position();
            frontiers
                .iter()
                .map(|f| Some((f.goal - here).norm() as f32))
                .collect()
        }
    }

    let set = load_split("val-mini").unwrap();
    let episode = set.episode("1004-0").unwrap();
    let config = Config::privileged_oracle();
    let target = episode.category().unwrap();
    let attributes = gamap::eval::runner::attributes_for(&config, episode).unwrap();
    let run = |ga_scorers: bool| {
        let mut sim =
            Simulator::for_episode_scene(&set.scenes, &episode.scene_id, config.sim.clone())
                .unwrap();
        let mut observation = sim.reset(&set, episode).unwrap();
        let needs = MethodNeeds {
            ga_scorers,
            target_scorer: false,
            inspection: false,
            detector_query: None,
        };
        let mut agent = Agent::with_policy(
            &config,
            target,
            attributes.clone(),
            observation.pose,
            Box::new(PrivilegedOracleDetector::new(
                target,
                config.detector.min_pixels,
            )),
            Box::new(FarthestFrontier),
            needs,
        )
        .unwrap();
        let mut scored = 0;
        for _ in 0..30 {
            let truth = sim.privileged().frame_truth();
            let trace = agent.step(&observation, Some(&truth)).unwrap();
            scored += usize::from(trace.scores.is_some());
            observation = sim.step(trace.action).unwrap();
            if sim.is_done() {
                break;
            }
        }
        // Cells the GA map has a score for (NaN where never scored).
        let ga_cells = agent
            .maps()
            .ga_scores()
            .iter()
            .filter(|v| v.is_finite())
            .count();
        (scored, ga_cells, agent.policy_name())
    };
    let (scored, ga_cells, name) = run(true);
    assert_eq!(name, "farthest-frontier");
    assert!(scored >= 12, "every frame is scored: {scored}");
    assert!(ga_cells > 100, "the GA map holds scores: {ga_cells} cells");
    let (scored, ga_cells, _) = run(false);
    assert_eq!((scored, ga_cells), (0, 0));
    // Every built-in method's needs: the GA map is GAMap's alone, and so is inspection.
    for m in Method::ALL {
        let needs = m.needs();
        assert_eq!(needs.ga_scorers, *m == Method::Gamap, "{m}");
        assert_eq!(needs.inspection, *m == Method::Gamap, "{m}");
        assert_eq!(needs.target_scorer, *m == Method::ValueMap, "{m}");
    }
}
