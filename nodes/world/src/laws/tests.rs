use super::*;
use crate::config::BubbleSpec;
use crate::grid::Grid;
use crate::testing::thesis_world;

fn p(x: f64, y: f64, z: f64) -> Point3<f64> {
    Point3::new(x, y, z)
}

const FAR: Point3<f64> = Point3::new(-1.5, 0.5, 10.0);

#[test]
fn a_uav_within_the_radius_pops_and_is_credited() {
    let mut w = World::new(&thesis_world(), 2);
    let out = w.apply_laws(0.0, &[p(-2.0, 0.05, 2.0), FAR]);
    assert_eq!(out.pops.len(), 1);
    assert_eq!(out.pops[0].bubble, 0);
    assert_eq!(out.pops[0].uav, 0);
    assert!(!w.bubbles()[0].available);
    // Already popped: no second reward.
    assert!(w.apply_laws(0.02, &[p(-2.0, 0.0, 2.0), FAR]).pops.is_empty());
}

#[test]
fn the_radius_is_strict_and_a_neighbour_can_pop_occasionally() {
    let mut w = World::new(&thesis_world(), 1);
    // 0.98 m away exactly: no pop.
    assert!(w.apply_laws(0.0, &[p(-2.0, 0.98, 2.0)]).pops.is_empty());
    // 0.95 m away, at the neighbouring way-point (-2, 1, 2) within tolerance.
    let out = w.apply_laws(0.02, &[p(-2.0, 0.95, 2.0)]);
    assert_eq!(out.pops.len(), 1);
}

#[test]
fn the_nearer_uav_wins_and_a_tie_goes_to_the_lower_id() {
    let mut w = World::new(&thesis_world(), 2);
    let out = w.apply_laws(0.0, &[p(-2.0, 0.3, 2.0), p(-2.0, 0.1, 2.0)]);
    assert_eq!((out.pops.len(), out.pops[0].uav), (1, 1));
    let mut w = World::new(&thesis_world(), 2);
    let out = w.apply_laws(0.0, &[p(-2.0, 0.2, 2.0), p(-2.0, -0.2, 2.0)]);
    assert_eq!((out.pops.len(), out.pops[0].uav), (1, 0));
}

#[test]
fn relapse_waits_for_the_time_and_for_every_uav_to_leave() {
    let mut w = World::new(&thesis_world(), 2);
    w.apply_laws(0.0, &[p(-2.0, 0.0, 2.0), FAR]);
    assert_eq!(w.time_reward(0, 1.98), TimeReward::RecentlyPopped);
    assert_eq!(w.time_reward(0, 2.0), TimeReward::PoppedAWhileAgo);
    // Gone away but too early.
    assert!(w.apply_laws(2.98, &[FAR, FAR]).relapses.is_empty());
    // Time is up but UAV 1 is now within the radius.
    assert!(w.apply_laws(3.0, &[FAR, p(-2.0, 0.5, 2.0)]).relapses.is_empty());
    // Both away: back, at exactly 3 s of tick arithmetic (150 * 0.02).
    let out = w.apply_laws(150.0 * 0.02 + 0.02, &[FAR, FAR]);
    assert_eq!(out.relapses, vec![0]);
    assert_eq!(w.time_reward(0, 4.0), TimeReward::Available);
}

#[test]
fn relapse_at_exactly_the_relapse_time() {
    let mut w = World::new(&thesis_world(), 1);
    let dt = 0.02;
    w.apply_laws(7.0 * dt, &[p(-2.0, 0.0, 2.0)]);
    let due = (7 + 150) as f64 * dt; // 3 s later in tick arithmetic
    assert_eq!(w.apply_laws(due, &[FAR]).relapses, vec![0]);
}

#[test]
fn collisions_count_once_per_approach() {
    let mut w = World::new(&thesis_world(), 2);
    let a = p(-1.5, 0.5, 2.5);
    let b = p(-1.5, 0.6, 2.5);
    assert_eq!(w.apply_laws(0.0, &[a, b]).collisions, 1);
    assert_eq!(w.apply_laws(0.02, &[a, b]).collisions, 0);
    assert_eq!(w.apply_laws(0.04, &[a, p(-1.5, 1.0, 2.5)]).collisions, 0);
    assert_eq!(w.apply_laws(0.06, &[a, b]).collisions, 1);
    assert_eq!(w.collisions(), 2);
}

#[test]
fn delete_and_add_model_services() {
    let mut w = World::new(&thesis_world(), 1);
    assert!(w.delete_model("bubble_9", 0.0).unwrap_err().contains("no bubble named 'bubble_9'"));
    assert_eq!(w.delete_model("bubble_2", 1.0), Ok(1));
    assert!(w.delete_model("bubble_2", 1.0).unwrap_err().contains("already popped"));
    assert_eq!(w.time_reward(1, 1.5), TimeReward::RecentlyPopped);
    // The relapse law applies as after any pop.
    assert!(w.apply_laws(3.9, &[FAR]).relapses.is_empty());
    assert_eq!(w.apply_laws(4.0, &[FAR]).relapses, vec![1]);
    w.delete_model("bubble_2", 5.0).unwrap();
    let err = w.add_model("bubble_2", Some([0.0, 0.0, 0.0])).unwrap_err();
    assert!(err.contains("not the registered place"), "{err}");
    assert!(w.add_model("bubble_2", Some([f64::NAN, 0.0, 0.0])).unwrap_err().contains("not finite"));
    assert!(!w.bubbles()[1].available, "a refused request changes nothing");
    assert_eq!(w.add_model("bubble_2", Some([-1.0, 1.0, 2.0])), Ok(1));
    assert!(w.add_model("bubble_2", None).unwrap_err().contains("already in the world"));
    // Restored now: no relapse pending any more.
    assert!(w.apply_laws(9.0, &[FAR]).relapses.is_empty());
}

#[test]
fn many_bubbles_pop_in_index_order() {
    let mut config = thesis_world();
    config.grid = Grid { origin: [0.0; 3], size: [10, 10, 1], spacing: 1.0 };
    config.bubbles = (0..100)
        .map(|i| BubbleSpec { name: format!("b{i}"), position: [(i / 10) as f64, (i % 10) as f64, 0.0] })
        .collect();
    let mut w = World::new(&config, 1);
    let out = w.apply_laws(0.0, &[p(4.5, 4.5, 0.0)]);
    let popped: Vec<usize> = out.pops.iter().map(|p| p.bubble).collect();
    assert_eq!(popped, vec![44, 45, 54, 55]);
}

#[test]
fn time_rewards_hold_until_the_earliest_recent_pop_ends() {
    let mut w = World::new(&thesis_world(), 1);
    assert_eq!(w.time_rewards_hold_until(0.0), f64::INFINITY, "no pop");
    w.delete_model("bubble_1", 1.0).unwrap();
    w.delete_model("bubble_2", 1.5).unwrap();
    // recent_pop_s = 2: bubble_1 stops being recent at 3.0, bubble_2 at 3.5.
    let until = w.time_rewards_hold_until(1.5);
    assert!(until < 3.0 && until > 3.0 - 1e-5, "{until}");
    let rewards = |t| (0..3).map(|i| w.time_reward(i, t)).collect::<Vec<_>>();
    assert_eq!(rewards(until - 1e-9), rewards(1.5), "held up to it");
    assert_ne!(rewards(3.0), rewards(1.5), "bubble_1 popped a while ago at 3.0");
    // Once bubble_1 is past, bubble_2 sets the bound; once both are, none.
    let until = w.time_rewards_hold_until(3.0);
    assert!(until < 3.5 && until > 3.5 - 1e-5, "{until}");
    assert_eq!(w.time_rewards_hold_until(3.5), f64::INFINITY);
}
