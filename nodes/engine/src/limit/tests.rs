use super::*;
use crate::{episode_specs, run_episodes};
use perpetua_world::BubbleSpec;

/// One UAV on two way-points 1 m apart, one bubble on the first.
fn one_uav_one_bubble(radius: f64, relapse_s: f64) -> Config {
    Config::load(
        None,
        &[
            "world.grid.origin=[0.0, 0.0, 2.0]".into(),
            "world.grid.size=[2, 1, 1]".into(),
            r#"world.bubbles=[{ name = "b", position = [0.0, 0.0, 2.0] }]"#.into(),
            format!("world.acceptance_radius={radius:?}"),
            format!("world.relapse_time_s={relapse_s:?}"),
            "experiment.uavs=1".into(),
            "experiment.start_points=[[1.0, 0.0, 2.0]]".into(),
            "experiment.start_sets=[[[1.0, 0.0, 2.0]]]".into(),
        ],
    )
    .unwrap()
}

#[test]
fn the_physics_moves_take_about_two_seconds_and_the_model_less() {
    let c = Config::thesis();
    let h = measure_hops(&c, 400);
    assert_eq!((h.hops, h.failed), (400, 0));
    assert!((1.6..2.2).contains(&h.shortest_s) && (2.0..2.5).contains(&h.mean_s), "{h:?}");
    let l = limit(&c).unwrap();
    assert!(l.hop_s < l.hop_times.shortest_s);
}

#[test]
fn one_uav_and_one_bubble_pop_once_per_round_trip() {
    // There and back: one pop per two moves, the relapse (3 s) running out
    // on the way back; the laws' bound (1/3 pops/s) is higher.
    let l = limit(&one_uav_one_bubble(0.9, 3.0)).unwrap();
    assert_eq!(l.relapse_units, (3.0 / l.unit_s).ceil() as u32, "{l:?}");
    assert!((l.uav_pops_per_s - 0.5 / l.hop_s).abs() < 1e-3, "{l:?}");
    assert_eq!(l.pops_per_s, l.uav_pops_per_s, "one UAV, below the laws' bound");
    assert!((l.laws_pops_per_s - 1.0 / 3.0).abs() < 1e-12);
    assert_eq!(l.bubbles_in_reach, 1);
    // In 60 s: about 60 / 4 = 15 pops (the window's ends add a few).
    assert!((15.0..=17.0).contains(&l.window_pops), "{l:?}");

    // A relapse of 9 s: no slower than round trips until it is over, and no
    // faster than once per relapse time less the rounding (a unit for each
    // move that fits in it).
    let l = limit(&one_uav_one_bubble(0.9, 9.0)).unwrap();
    let round_trips = (9.0 / (2.0 * l.hop_s)).ceil();
    assert!(l.uav_pops_per_s >= 1.0 / (2.0 * l.hop_s * round_trips) - 1e-3, "{l:?}");
    let moves = (9.0 / l.hop_s).floor() + 1.0;
    assert!(l.uav_pops_per_s <= 1.0 / (9.0 - moves * l.unit_s), "{l:?}");
    assert!(l.pops_per_s <= l.laws_pops_per_s + 1e-12);
}

#[test]
fn bubbles_out_of_reach_give_nothing() {
    let mut c = Config::thesis();
    // Far from every way-point and move (not a world the loader accepts).
    c.world.bubbles = vec![BubbleSpec { name: "far".into(), position: [20.0, 20.0, 20.0] }];
    let l = limit(&c).unwrap();
    assert_eq!(
        (l.pops_per_s, l.bubbles_in_reach, l.episode_pops, l.cumulative_reward_sum),
        (0.0, 0, 0.0, 0.0)
    );
    c.world.bubbles.clear();
    assert_eq!(limit(&c).unwrap().pops_per_s, 0.0);
}

#[test]
fn a_world_too_large_for_the_model_says_so() {
    let c = Config::load(None, &["world.relapse_time_s=60.0".into()]).unwrap();
    let e = limit(&c).unwrap_err().to_string();
    assert!(e.contains("states per UAV") && e.contains("shorter relapse time"), "{e}");
}

#[test]
fn no_episode_of_any_algorithm_beats_the_bound() {
    for radius in [0.9, 0.98, 1.0] {
        let c = Config::load(None, &[format!("world.acceptance_radius={radius:?}")]).unwrap();
        let l = limit(&c).unwrap();
        let episodes = run_episodes(&c, &episode_specs(&c), 0, &|_| {});
        for e in &episodes {
            let what = format!("r = {radius}, {} {:?}", e.spec.algorithm, e.spec.starts);
            assert!(
                f64::from(e.pops_sum()) <= l.episode_pops,
                "{what}: {} > {}",
                e.pops_sum(),
                l.episode_pops
            );
            let last_60 = e.pops_in_last(60.0);
            assert!(f64::from(last_60) <= l.window_pops, "{what}: {last_60} in 60 s > {}", l.window_pops);
            assert!(f64::from(last_60) / 60.0 <= l.pops_per_s, "{what}: {last_60} in 60 s");
            assert!(e.cumulative_reward_sum() <= l.cumulative_reward_sum, "{what}");
        }
        // And it is not far off: the best algorithm gets more than half.
        let best = episodes.iter().map(|e| f64::from(e.pops_sum())).fold(0.0, f64::max) / c.duration_s;
        assert!(best > 0.5 * l.pops_per_s, "r = {radius}: best {best} pops/s against {l:?}");
    }
}
