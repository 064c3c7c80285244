//! The generated types over real DDS (ros2-client on RustDDS, RTPS over
//! loopback only): a topic and a service between two participants.

#![cfg(feature = "ros2")]

use std::net::Ipv4Addr;
use std::time::{Duration, Instant};

use perpetua_msgs::perpetua_msgs::msg::UavState;
use perpetua_msgs::perpetua_msgs::srv::{AddModel, AddModel_Request, AddModel_Response};
use perpetua_msgs::ros2::{message_type_name, service_type_name};
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::qos::{Durability, History};
use ros2_client::{Context, Name, Node, NodeName, NodeOptions, QosProfile, ServiceMapping};

/// A domain of this test process's own, so parallel runs do not meet.
fn domain() -> u16 {
    (std::process::id() % 100) as u16 + 120
}

fn node(name: &str) -> Node {
    let dp = DomainParticipantBuilder::new(domain())
        .with_only_networks([Ipv4Addr::LOCALHOST])
        .build()
        .expect("a loopback-only participant");
    let context = Context::from_domain_participant(dp).expect("a context");
    context.new_node(NodeName::new("/", name).unwrap(), NodeOptions::new()).expect("a node")
}

fn until<T>(what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_topic_and_a_service_between_two_participants() {
    let mut a = node("perpetua_msgs_test_a");
    let mut b = node("perpetua_msgs_test_b");
    let qos = QosProfile::publisher_default()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 10 });

    let topic_a =
        a.create_topic(&Name::new("/", "uav_0").unwrap(), message_type_name::<UavState>(), &qos).unwrap();
    let topic_b =
        b.create_topic(&Name::new("/", "uav_0").unwrap(), message_type_name::<UavState>(), &qos).unwrap();
    let publisher = a.create_publisher::<UavState>(&topic_a, Some(qos.clone())).unwrap();
    let subscription = b.create_subscription::<UavState>(&topic_b, Some(qos.clone())).unwrap();
    let sent = UavState {
        uav_id: 1,
        time_rewards: vec![3, 0, 2],
        state_index: 1079,
        moving: true,
        ..Default::default()
    };
    publisher.publish(sent.clone()).unwrap();
    // Transient-local: the late-matching reader still gets the sample.
    let (got, _) = until("the UavState sample", || subscription.take().unwrap());
    assert_eq!(got, sent);

    let service_qos = QosProfile::publisher_default();
    let name = Name::new("/", "add_model").unwrap();
    let server = a
        .create_server::<AddModel_Request, AddModel_Response>(
            ServiceMapping::Enhanced,
            &name,
            &service_type_name::<AddModel>(),
            service_qos.clone(),
            service_qos.clone(),
        )
        .unwrap();
    let client = b
        .create_client::<AddModel_Request, AddModel_Response>(
            ServiceMapping::Enhanced,
            &name,
            &service_type_name::<AddModel>(),
            service_qos.clone(),
            service_qos,
        )
        .unwrap();
    // Volatile requests sent before matching are lost: resend until answered.
    let response = until("the AddModel response", || {
        client.send_request(AddModel_Request { name: "bubble_2".into(), ..Default::default() }).unwrap();
        let deadline = Instant::now() + Duration::from_millis(300);
        while Instant::now() < deadline {
            if let Some((id, request)) = server.receive_request().unwrap() {
                let status_message = format!("no bubble named '{}'", request.name);
                server.send_response(id, AddModel_Response { success: false, status_message }).unwrap();
            }
            if let Some((_, response)) = client.receive_response().unwrap() {
                return Some(response);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        None
    });
    assert_eq!(
        response,
        AddModel_Response { success: false, status_message: "no bubble named 'bubble_2'".into() }
    );
}
