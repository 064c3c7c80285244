use super::*;
use crate::config::Config;

fn spec(algorithm: Algorithm, a: (i32, i32, i32), b: (i32, i32, i32)) -> EpisodeSpec {
    EpisodeSpec { algorithm, starts: vec![Cell::new(a.0, a.1, a.2), Cell::new(b.0, b.1, b.2)] }
}

fn short(duration: f64) -> Config {
    let mut c = Config::thesis();
    c.duration_s = duration;
    c
}

#[test]
fn the_same_seed_gives_the_same_time_series_bit_for_bit() {
    let c = short(120.0);
    let a = run_episode(&c, spec(Algorithm::QHtn, (0, 1, 0), (1, 1, 1)));
    let b = run_episode(&c, spec(Algorithm::QHtn, (0, 1, 0), (1, 1, 1)));
    assert_eq!(a, b);
    let bits = |r: &EpisodeResult| -> Vec<u64> {
        r.samples.iter().flat_map(|s| s.uavs.iter().map(|u| u.cumulative_reward.to_bits())).collect()
    };
    assert_eq!(bits(&a), bits(&b));
    let mut other_seed = c.clone();
    other_seed.seed = 2;
    assert_ne!(a, run_episode(&other_seed, spec(Algorithm::QHtn, (0, 1, 0), (1, 1, 1))));
}

/// Counts what the action server publishes; `wants` what is published
/// again unchanged, as a recorder of the graph does, or not.
#[derive(Default)]
struct Recording {
    wants: bool,
    states: usize,
    markers: usize,
    decisions: Vec<(usize, f64)>,
}

impl EpisodeObserver for Recording {
    fn wants_republished(&self) -> bool {
        self.wants
    }
    fn on_server_output(&mut self, output: &ServerOutput, _server: &ActionServerProtocol) {
        match output {
            ServerOutput::State { .. } => self.states += 1,
            ServerOutput::Markers => self.markers += 1,
            _ => {}
        }
    }
    fn on_controller_output(&mut self, output: &ControllerOutput, controller: &ControllerProtocol) {
        if let ControllerOutput::Telemetry { t, .. } = output {
            self.decisions.push((controller.uav(), *t));
        }
    }
}

#[test]
fn an_episode_runs_the_same_whether_or_not_its_observer_wants_what_is_published_again() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../launch_scripts/worlds/large.toml");
    let mut large = Config::load(Some(std::path::Path::new(path)), &[]).unwrap();
    large.duration_s = 60.0;
    let thesis = short(120.0);
    for (c, starts) in
        [(&thesis, spec(Algorithm::Q, (0, 1, 0), (1, 1, 1)).starts), (&large, large.start_sets()[0].clone())]
    {
        for algorithm in Algorithm::ALL {
            let spec = EpisodeSpec { algorithm, starts: starts.clone() };
            let mut all = Recording { wants: true, ..Recording::default() };
            let mut changes = Recording::default();
            let a = Engine::new(c, spec.clone()).run(&mut all);
            let b = Engine::new(c, spec.clone()).run(&mut changes);
            assert_eq!(a, b, "{algorithm}");
            assert_eq!(a, run_episode(c, spec), "{algorithm}");
            assert_eq!(all.decisions, changes.decisions, "{algorithm}");
            // A state every 0.1 s per UAV at least, and markers, only when wanted.
            let ticks = (c.duration_s / c.physics.dt) as usize;
            assert!(all.states >= starts.len() * ticks / 5, "{algorithm}: {} states", all.states);
            assert!(changes.states < all.states / 2, "{algorithm}: {} states", changes.states);
            assert!(all.markers >= ticks / 5 && changes.markers == 0, "{algorithm}");
        }
    }
}

#[test]
fn samples_every_second_from_zero_to_the_end() {
    let r = run_episode(&short(10.5), spec(Algorithm::Q, (0, 1, 0), (1, 1, 1)));
    let times: Vec<f64> = r.samples.iter().map(|s| s.t).collect();
    assert_eq!(times.len(), 12, "{times:?}");
    assert_eq!(times[0], 0.0);
    assert!((times[10] - 10.0).abs() < 1e-9);
    assert!((times[11] - 10.5).abs() < 1e-9);
}

#[test]
fn both_uavs_move_learn_and_collect() {
    let r = run_episode(&short(300.0), spec(Algorithm::QHtn, (0, 1, 0), (1, 1, 1)));
    for u in &r.last().uavs {
        assert!(u.decisions > 50, "{u:?}");
        assert!(u.pops > 5, "{u:?}");
        assert!(u.cumulative_reward > 0.0, "{u:?}");
        assert!(u.states_visited > 1, "{u:?}");
        assert!(u.sources.planner > u.sources.random, "{u:?}");
    }
    // Monotone metrics never go down.
    for w in r.samples.windows(2) {
        for (a, b) in w[0].uavs.iter().zip(&w[1].uavs) {
            assert!(b.pops >= a.pops && b.states_visited >= a.states_visited);
            assert!(b.cumulative_reward >= a.cumulative_reward);
        }
    }
}

#[test]
fn a_uav_starting_on_a_bubble_pops_it_at_t0_as_its_first_moves_reward() {
    let mut engine = Engine::new(&short(30.0), spec(Algorithm::Q, (0, 0, 0), (1, 1, 1)));
    engine.step(&mut NoObserver);
    assert_eq!(engine.server().core().pops(), &[1, 0]);
    assert_eq!(engine.sample().uavs[0].cumulative_reward, 0.0, "not credited before the move ends");
    while engine.controller(0).unwrap().telemetry().moves_finished == 0 {
        engine.step(&mut NoObserver);
    }
    assert!(engine.controller(0).unwrap().telemetry().cumulative_reward >= 1.0);
}

#[test]
fn rewards_of_moves_still_running_at_the_end_are_pops_but_not_learned() {
    let mut engine = Engine::new(&short(40.0), spec(Algorithm::QHtn, (0, 1, 0), (1, 1, 1)));
    while !engine.finished() {
        engine.step(&mut NoObserver);
    }
    for (u, &pops) in engine.server().core().pops().iter().enumerate() {
        let c = engine.controller(u).unwrap();
        let learned = c.telemetry().rewards;
        assert!(learned <= u64::from(pops));
        assert!(u64::from(pops) - learned <= 1, "at most the running move's pop is unlearned");
    }
}

#[test]
fn off_target_pops_happen_occasionally_at_098_and_never_at_090() {
    let mut c = short(300.0);
    let specs: Vec<EpisodeSpec> = c
        .start_sets()
        .into_iter()
        .take(10)
        .map(|starts| EpisodeSpec { algorithm: Algorithm::Q, starts })
        .collect();
    let count = |c: &Config| {
        specs
            .iter()
            .map(|s| run_episode(c, s.clone()))
            .fold((0u64, 0u64), |(off, all), r| (off + r.off_target_pops, all + u64::from(r.pops_sum())))
    };
    let (off, all) = count(&c);
    let share = off as f64 / all as f64;
    assert!(share > 0.0 && share < 0.15, "{off} of {all} pops off target");
    c.world.acceptance_radius = 0.9;
    assert_eq!(count(&c).0, 0);
}

#[test]
fn a_large_world_with_eight_uavs_runs() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../launch_scripts/worlds/large.toml");
    let mut c = Config::load(Some(std::path::Path::new(path)), &[]).unwrap();
    c.duration_s = 60.0;
    for algorithm in Algorithm::ALL {
        let r = run_episode(&c, EpisodeSpec { algorithm, starts: c.start_sets()[0].clone() });
        assert_eq!(r.last().uavs.len(), 8);
        assert!(r.last().uavs.iter().all(|u| u.decisions > 5), "{algorithm}");
    }
}

#[test]
fn a_single_uav_runs() {
    let c = Config::load(None, &["experiment.uavs=1".into()]).unwrap();
    let r = run_episode(&c, EpisodeSpec { algorithm: Algorithm::QHtn, starts: c.start_sets()[1].clone() });
    assert!(r.pops_sum() > 10);
    assert_eq!(r.last().collisions, 0);
}

/// An agent outside the engine, as the Python environment's users are:
/// it learns from the bubbles credited to its UAV since it last learned
/// (since t = 0 the first time: a pop at t = 0 is its first move's) and
/// decides from the request's state.
struct OutsideAgent {
    controller: Controller,
    pops_learned: u32,
}

fn run_outside(c: &Config, s: &EpisodeSpec) -> (Vec<Controller>, Vec<u32>, Vec<usize>) {
    let grid = &c.world.grid;
    let mut agents: Vec<OutsideAgent> = (0..s.starts.len())
        .map(|u| OutsideAgent {
            controller: Controller::new(
                u,
                s.algorithm,
                c.agent,
                &c.world,
                crate::seeds::stream_seed(c.seed, s.algorithm, grid, &s.starts, Component::Agent(u)),
            ),
            pops_learned: 0,
        })
        .collect();
    let mut engine = Engine::external(c, s.starts.clone(), s.algorithm.name());
    let mut acting = Vec::new();
    loop {
        let waiting = engine.advance(&mut NoObserver);
        if engine.finished() {
            assert!(waiting.is_empty());
            break;
        }
        acting.push(waiting.len());
        for u in waiting {
            let request = engine.controller_protocol(u).decision_request().expect("awaited").clone();
            let a = &mut agents[u];
            let pops = engine.server().core().pops()[u];
            if a.controller.awaiting_result() {
                a.controller.learn(pops - a.pops_learned, &request.state);
                a.pops_learned = pops;
            }
            let d = a.controller.decide(request.t, &request.state, &request.others);
            engine.decide(u, d.mv).expect("the agent's moves are legal");
        }
    }
    let pops = engine.server().core().pops().to_vec();
    (agents.into_iter().map(|a| a.controller).collect(), pops, acting)
}

#[test]
fn decisions_taken_from_outside_give_the_built_in_episode_bit_for_bit() {
    let c = short(120.0);
    for algorithm in Algorithm::ALL {
        for s in [spec(algorithm, (0, 1, 0), (1, 1, 1)), spec(algorithm, (0, 0, 0), (1, 1, 1))] {
            let mut built_in = Engine::new(&c, s.clone());
            while !built_in.started || !built_in.finished() {
                built_in.step(&mut NoObserver);
            }
            let (outside, pops, acting) = run_outside(&c, &s);
            assert_eq!(pops, built_in.server().core().pops(), "{algorithm}");
            for (u, o) in outside.iter().enumerate() {
                let b = built_in.controller(u).unwrap();
                assert_eq!(o.telemetry(), b.telemetry(), "{algorithm} uav {u}");
                assert_eq!(o.dictionary(), b.dictionary(), "{algorithm} uav {u}");
                assert!(o.telemetry().decisions > 20);
            }
            // The first turn in lockstep: UAV 0, then UAV 1, alone at t = 0.
            assert_eq!(acting[..2], [1, 1]);
        }
    }
}

#[test]
fn an_outside_decision_off_the_grid_or_not_awaited_is_refused_naming_the_legal_moves() {
    let c = short(10.0);
    let mut engine = Engine::external(&c, vec![Cell::new(0, 0, 0), Cell::new(1, 1, 1)], "external");
    assert_eq!(engine.advance(&mut NoObserver), [0]);
    let e = engine.decide(0, Move::MoveLeft).unwrap_err();
    assert!(e.contains("uav_0: 0 (move_left) leaves the grid"), "{e}");
    assert!(e.contains("legal moves there: 1 (move_right), 3 (move_forward), 5 (move_up)"), "{e}");
    let e = engine.decide(1, Move::MoveLeft).unwrap_err();
    assert_eq!(e, "uav_1 does not need a decision now");
    assert_eq!(engine.decide(2, Move::MoveLeft).unwrap_err(), "there is no uav_2");
    engine.decide(0, Move::MoveRight).unwrap();
    assert_eq!(engine.advance(&mut NoObserver), [1]);
}
