use super::*;
use crate::geometry_msgs::msg::{Point, PoseStamped};
use crate::perpetua_msgs::action::Move_Goal;
use crate::perpetua_msgs::msg::{Bubbles, UavState};
use crate::perpetua_msgs::srv::AddModel_Request;
use crate::visualization_msgs::msg::Marker;
use proptest::prelude::*;

macro_rules! round_trip {
    ($t:ty) => {
        for k in 0..20 {
            let v = <$t as Sample>::sample(k);
            let bytes = to_cdr(&v).unwrap();
            assert_eq!(from_cdr::<$t>(&bytes).unwrap(), v, "{}", <$t as RosMessage>::TYPE_NAME);
        }
    };
}

#[test]
fn every_type_round_trips() {
    for_each_type!(round_trip);
}

#[test]
fn names_follow_ros_2_conventions() {
    assert_eq!(UavState::DDS_TYPE_NAME, "perpetua_msgs::msg::dds_::UavState_");
    assert_eq!(AddModel_Request::TYPE_NAME, "perpetua_msgs/srv/AddModel_Request");
    assert_eq!(AddModel_Request::DDS_TYPE_NAME, "perpetua_msgs::srv::dds_::AddModel_Request_");
    assert_eq!(Move_Goal::DDS_TYPE_NAME, "perpetua_msgs::action::dds_::Move_Goal_");
    assert_eq!(Move_Goal::MOVE_FORWARD, "move_forward");
    assert_eq!(crate::perpetua_msgs::msg::LearningTelemetry::SOURCE_PLANNER, "planner");
    assert!(TYPE_NAMES.contains(&"rosgraph_msgs/msg/Clock"));
}

#[test]
fn schema_text_lists_each_dependency_once_as_rosbag2_does() {
    let s = PoseStamped::SCHEMA;
    assert!(s.starts_with("std_msgs/Header header\ngeometry_msgs/Pose pose\n"), "{s}");
    let sep = format!("{}\nMSG: ", "=".repeat(80));
    let deps: Vec<&str> = s.split(&sep).skip(1).map(|d| d.lines().next().unwrap()).collect();
    assert_eq!(
        deps,
        [
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion"
        ]
    );
    let b = Bubbles::SCHEMA;
    assert_eq!(b.matches("MSG: builtin_interfaces/Time\n").count(), 1, "{b}");
    assert!(b.contains("MSG: perpetua_msgs/Bubble\n"));
    assert!(Marker::SCHEMA.contains("MSG: sensor_msgs/CompressedImage\n"));
}

#[test]
fn encoding_is_ros_2_cdr() {
    let p = Point { x: 1.0, y: 2.0, z: 3.0 };
    let bytes = to_cdr(&p).unwrap();
    assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
    assert_eq!(bytes.len(), 4 + 24);
    assert_eq!(&bytes[4..12], &1.0f64.to_le_bytes());
    // A string is a u32 length counting the NUL, the bytes, the NUL; the
    // following u32 is aligned to 4 from the start of the body.
    let req = AddModel_Request { name: "ab".into(), has_position: true, position: p };
    let bytes = to_cdr(&req).unwrap();
    assert_eq!(&bytes[4..11], &[3, 0, 0, 0, b'a', b'b', 0]);
    assert_eq!(bytes[11], 1, "bool right after the string");
    // The f64 that follows is aligned to 8 from the start of the body: no
    // padding is needed at body offset 8.
    assert_eq!(&bytes[12..20], &1.0f64.to_le_bytes());
}

#[test]
fn malformed_payloads_are_errors() {
    assert!(matches!(from_cdr::<UavState>(&[0, 1]), Err(CdrError::TooShort(2))));
    assert!(matches!(from_cdr::<UavState>(&[7, 7, 0, 0, 1, 2, 3]), Err(CdrError::Encapsulation(7, 7))));
    let bytes = to_cdr(&<UavState as Sample>::sample(3)).unwrap();
    for cut in 4..bytes.len() {
        assert!(from_cdr::<UavState>(&bytes[..cut]).is_err(), "truncated at {cut}");
    }
    // A sequence that claims four billion elements.
    let mut huge = to_cdr(&Bubbles::default()).unwrap();
    let at = huge.len() - 4;
    huge[at..].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(from_cdr::<Bubbles>(&huge).is_err());
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        let _ = from_cdr::<UavState>(&bytes);
        let _ = from_cdr::<Marker>(&bytes);
        let _ = from_cdr::<Bubbles>(&bytes);
        let mut with_header = vec![0, 1, 0, 0];
        with_header.extend_from_slice(&bytes);
        let _ = from_cdr::<UavState>(&with_header);
        let _ = from_cdr::<Marker>(&with_header);
    }
}
