//! The four nodes as real processes over real DDS (RTPS on loopback):
//! an episode where both UAVs move and learn, pops and relapses seen from
//! outside, the bubble services, a move goal from a test client, the
//! parameters and an external /clock.

mod common;

use std::time::{Duration, Instant};

use common::*;
use perpetua_msgs::perpetua_msgs::msg::{Bubbles, LearningTelemetry, RewardCollected};
use perpetua_msgs::ros2::message_type_name;

fn seconds(t: &perpetua_msgs::builtin_interfaces::msg::Time) -> f64 {
    f64::from(t.sec) + f64::from(t.nanosec) * 1e-9
}

#[test]
fn an_episode_over_dds_moves_learns_pops_and_relapses() {
    let domain = domain(0);
    let mut node = test_node(domain, "observer");
    let mut telemetry = Vec::new();
    let mut rewards = Vec::new();
    for uav in 0..2 {
        let t = node
            .create_topic(
                &name(&format!("/uav_{uav}/telemetry")),
                message_type_name::<LearningTelemetry>(),
                &keep_all(),
            )
            .unwrap();
        telemetry.push(node.create_subscription::<LearningTelemetry>(&t, Some(keep_all())).unwrap());
        let t = node
            .create_topic(
                &name(&format!("/uav{uav}_reward_collected")),
                message_type_name::<RewardCollected>(),
                &keep_all(),
            )
            .unwrap();
        rewards.push(node.create_subscription::<RewardCollected>(&t, Some(keep_all())).unwrap());
    }
    let t = node.create_topic(&name("/bubbles"), message_type_name::<Bubbles>(), &keep_all()).unwrap();
    let bubbles_sub = node.create_subscription::<Bubbles>(&t, Some(keep_all())).unwrap();

    let mut launch = start(domain, &["launch", "--duration", "40", "--rtf", "5", "--algorithm", "q_htn"]);
    let (mut tel, mut rew, mut bub) = (vec![vec![], vec![]], vec![vec![], vec![]], vec![]);
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        for u in 0..2 {
            drain(&telemetry[u], &mut tel[u]);
            drain(&rewards[u], &mut rew[u]);
        }
        drain(&bubbles_sub, &mut bub);
        if let Some(status) = launch.0.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "the launch did not end");
        std::thread::sleep(Duration::from_millis(5));
    };
    std::thread::sleep(Duration::from_millis(300));
    for u in 0..2 {
        drain(&telemetry[u], &mut tel[u]);
        drain(&rewards[u], &mut rew[u]);
    }
    drain(&bubbles_sub, &mut bub);
    assert!(status.success(), "perpetua launch failed: {status}");

    for u in 0..2 {
        let t = &tel[u];
        assert!(t.len() >= 8, "UAV {u} made {} decisions in 40 s", t.len());
        let decisions: Vec<u64> = t.iter().map(|m| m.decisions).collect();
        assert!(
            decisions.windows(2).all(|w| w[1] == w[0] + 1),
            "one telemetry message per decision: {decisions:?}"
        );
        assert!(t.iter().all(|m| m.algorithm == "q_htn" && m.uav_id == u as u32));
        assert!(t.last().unwrap().states_visited >= 2);
        // Every pop is one reward message with the UAV's running total.
        let totals: Vec<u32> = rew[u].iter().map(|r| r.total).collect();
        assert_eq!(totals, (1..=rew[u].len() as u32).collect::<Vec<_>>(), "UAV {u}");
        // What the controller learned is what the action server credited
        // for its finished moves.
        assert!(t.last().unwrap().pops as usize <= rew[u].len());
    }
    let pops: usize = rew.iter().map(Vec::len).sum();
    assert!(pops >= 3, "only {pops} pops in 40 s of q_htn");
    // Each popped bubble is unavailable until at least 3 s after its pop.
    for r in rew.iter().flatten() {
        let t_pop = seconds(&r.header.stamp);
        let back = bub
            .iter()
            .filter(|b| seconds(&b.header.stamp) > t_pop)
            .find(|b| b.bubbles.iter().any(|x| x.name == r.bubble_name && x.available));
        if let Some(b) = back {
            assert!(seconds(&b.header.stamp) + 1e-6 >= t_pop + 3.0, "{} back too soon", r.bubble_name);
        }
    }
    let relapsed = rew.iter().flatten().filter(|r| {
        let t_pop = seconds(&r.header.stamp);
        bub.iter().any(|b| {
            seconds(&b.header.stamp) > t_pop
                && b.bubbles.iter().any(|x| x.name == r.bubble_name && x.available)
        })
    });
    assert!(relapsed.count() >= 1, "no bubble came back");
}
