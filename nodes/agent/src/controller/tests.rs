use super::*;
use perpetua_world::testing::thesis_world;
use perpetua_world::Direction;

fn state_at(ix: i32, iy: i32, iz: i32) -> UavState {
    UavState {
        waypoint: Cell::new(ix, iy, iz),
        time_rewards: vec![TimeReward::Available; 3],
        direction: Direction::None,
    }
}

fn controller(algorithm: Algorithm, seed: u64) -> Controller {
    Controller::new(0, algorithm, AgentParams::thesis(), &thesis_world(), seed)
}

/// Decides `n` times in one state, answering each with no reward.
fn sources(c: &mut Controller, t: f64, n: usize) -> SourceCounts {
    let s = state_at(0, 1, 0);
    for _ in 0..n {
        c.decide(t, &s, &[]);
        c.learn(0, &s);
    }
    c.telemetry().sources
}

#[test]
fn eps_decays_from_eps_0_to_its_floor() {
    let p = AgentParams::thesis();
    assert_eq!(p.decaying_eps(0.0), 1.0);
    assert!((p.decaying_eps(60.0) - (-1.0f64).exp()).abs() < 1e-15);
    assert_eq!(p.decaying_eps(1000.0), 0.05);
}

#[test]
fn algorithm_1_explores_with_probability_eps() {
    let start = sources(&mut controller(Algorithm::Q, 1), 0.0, 1000);
    assert_eq!((start.random, start.planner), (1000, 0));
    let late = sources(&mut controller(Algorithm::Q, 1), 1000.0, 4000);
    assert!((120..280).contains(&late.random), "{late:?}"); // 5% of 4000 = 200
    assert_eq!(late.planner, 0);
}

#[test]
fn algorithm_2_asks_the_planner_70_percent_of_the_time() {
    let c = sources(&mut controller(Algorithm::QHtn, 2), 0.0, 10_000);
    let share = |n: u64| n as f64 / 10_000.0;
    assert!((share(c.random) - 0.1).abs() < 0.015, "{c:?}");
    assert!((share(c.optimal) - 0.2).abs() < 0.02, "{c:?}");
    assert!((share(c.planner) - 0.7).abs() < 0.02, "{c:?}");
    assert_eq!(c.no_plan, 0);
}

#[test]
fn the_planners_move_is_the_first_of_its_plan() {
    let mut c = controller(Algorithm::HtnOnly, 3);
    // At (-2, 1, 2) the nearest bubble is bubble_1 at (-2, 0, 2): backward.
    let d = c.decide(0.0, &state_at(0, 1, 0), &[]);
    assert_eq!((d.mv, d.source), (Move::MoveBackward, ActionSource::Planner));
}

#[test]
fn no_plan_falls_back_to_the_optimal_action() {
    let mut c = controller(Algorithm::HtnOnly, 4);
    let mut s = state_at(0, 1, 0);
    s.time_rewards = vec![TimeReward::RecentlyPopped; 3];
    let d = c.decide(0.0, &s, &[]);
    assert_eq!(d.source, ActionSource::Optimal);
    assert!(d.no_plan);
    assert_eq!(c.telemetry().sources.no_plan, 1);
}

#[test]
fn random_baseline_never_exploits() {
    let c = sources(&mut controller(Algorithm::Random, 5), 500.0, 500);
    assert_eq!((c.random, c.optimal, c.planner), (500, 0, 0));
}

#[test]
fn cumulative_reward_discounts_by_decision_step() {
    let mut c = controller(Algorithm::Q, 6);
    let s = state_at(0, 0, 0);
    for r in [1, 0, 1, 2] {
        c.decide(0.0, &s, &[]);
        c.learn(r, &s).unwrap();
    }
    let expected = 1.0 + 0.95f64.powi(2) + 2.0 * 0.95f64.powi(3);
    assert!((c.telemetry().cumulative_reward - expected).abs() < 1e-12);
    assert_eq!(c.telemetry().rewards, 4);
}

#[test]
fn a_result_without_a_decision_is_ignored() {
    let mut c = controller(Algorithm::Q, 7);
    assert_eq!(c.learn(1, &state_at(0, 0, 0)), None);
    assert_eq!(c.telemetry().cumulative_reward, 0.0);
}

#[test]
fn states_visited_counts_decision_and_reached_states() {
    let mut c = controller(Algorithm::Q, 8);
    c.decide(0.0, &state_at(0, 0, 0), &[]);
    c.learn(0, &state_at(1, 0, 0));
    assert_eq!(c.telemetry().states_visited, 2);
}

#[test]
fn same_seed_same_decisions() {
    let run = |seed| {
        let mut c = controller(Algorithm::QHtn, seed);
        let s = state_at(1, 0, 0);
        (0..200)
            .map(|i| {
                let d = c.decide(f64::from(i), &s, &[]);
                c.learn((i % 3) as u32, &s);
                d.mv
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(run(11), run(11));
    assert_ne!(run(11), run(12));
}

#[test]
fn algorithm_names_round_trip_and_unknown_is_explained() {
    for a in Algorithm::ALL {
        assert_eq!(Algorithm::from_name(a.name()), Ok(a));
    }
    let err = Algorithm::from_name("sarsa").unwrap_err();
    assert!(err.contains("allowed: q, q_htn, random, htn_only"));
}
