//! The messages of perpetua's ROS 2 graph: the `perpetua_msgs` interface
//! package under `msgs/` and the standard types the graph uses
//! (`builtin_interfaces`, `std_msgs`, `geometry_msgs`, `rosgraph_msgs`,
//! `visualization_msgs`, ...), as Rust types generated at build time from
//! their definition files, so that the files stay the one definition.
//!
//! Each type implements [`RosMessage`]: its ROS and DDS type names, its
//! definition and the ros2msg schema text rosbag2 writes into MCAP. Values
//! encode to and from CDR as ROS 2 sends them with [`to_cdr`] and
//! [`from_cdr`].
//!
//! ```
//! use perpetua_msgs::{from_cdr, to_cdr, RosMessage};
//! use perpetua_msgs::perpetua_msgs::msg::UavState;
//!
//! let state = UavState { uav_id: 1, time_rewards: vec![3, 0, 2], ..Default::default() };
//! let bytes = to_cdr(&state).unwrap();
//! assert_eq!(from_cdr::<UavState>(&bytes).unwrap(), state);
//! assert_eq!(UavState::TYPE_NAME, "perpetua_msgs/msg/UavState");
//! assert_eq!(UavState::DIRECTION_POSITIVE_X, 2);
//! ```
#![warn(missing_docs, unreachable_pub)]

use serde::de::DeserializeOwned;
use serde::Serialize;

include!(concat!(env!("OUT_DIR"), "/generated.rs"));

/// What every generated type knows about itself.
pub trait RosMessage: Serialize + DeserializeOwned + Clone + Default + PartialEq + std::fmt::Debug {
    /// The ROS name, e.g. `geometry_msgs/msg/PoseStamped`.
    const TYPE_NAME: &'static str;
    /// The DDS name, e.g. `geometry_msgs::msg::dds_::PoseStamped_`.
    const DDS_TYPE_NAME: &'static str;
    /// The definition text, as in its file.
    const DEFINITION: &'static str;
    /// The ros2msg schema: the definition and each dependency, as rosbag2
    /// writes it into MCAP.
    const SCHEMA: &'static str;
    /// The REP 2011 type hash, `RIHS01_` and 64 hex digits, as rosidl
    /// computes it.
    const TYPE_HASH: &'static str;
}

/// The REP 2011 type hash of a type by its ROS name
/// (`perpetua_msgs/msg/UavState`), if it is generated here.
pub fn type_hash(type_name: &str) -> Option<&'static str> {
    TYPE_HASHES.binary_search_by(|(n, _)| (*n).cmp(type_name)).ok().map(|i| TYPE_HASHES[i].1)
}

/// A service: its request and response types and its ROS name.
pub trait RosService {
    /// The request.
    type Request: RosMessage;
    /// The response.
    type Response: RosMessage;
    /// Its package, e.g. `perpetua_msgs`.
    const PACKAGE: &'static str;
    /// Its name, e.g. `AddModel`.
    const NAME: &'static str;
    /// Its REP 2011 type hash.
    const TYPE_HASH: &'static str;
}

/// An action: its goal, result and feedback types and its ROS name.
pub trait RosAction {
    /// The goal.
    type Goal: RosMessage;
    /// The result.
    type Result: RosMessage;
    /// The feedback.
    type Feedback: RosMessage;
    /// Its package.
    const PACKAGE: &'static str;
    /// Its name, e.g. `Move`.
    const NAME: &'static str;
    /// Its REP 2011 type hash.
    const TYPE_HASH: &'static str;
}

/// The names ros2-client wants for topics, services and actions of the
/// generated types (every generated type also implements
/// `ros2_client::Message`).
#[cfg(feature = "ros2")]
pub mod ros2 {
    use super::{RosAction, RosMessage, RosService};
    use ros2_client::{ActionTypeName, MessageTypeName, ServiceTypeName};

    /// The type name of a topic's message type (a `msg` type).
    pub fn message_type_name<M: RosMessage>() -> MessageTypeName {
        let mut parts = M::TYPE_NAME.split('/');
        let (package, kind, name) = (parts.next().unwrap(), parts.next().unwrap(), parts.next().unwrap());
        assert_eq!(
            kind,
            "msg",
            "{} is not a msg type; use service_type_name or action_type_name",
            M::TYPE_NAME
        );
        MessageTypeName::new(package, name)
    }

    /// The type name of a service.
    pub fn service_type_name<S: RosService>() -> ServiceTypeName {
        ServiceTypeName::new(S::PACKAGE, S::NAME)
    }

    /// The type name of an action.
    pub fn action_type_name<A: RosAction>() -> ActionTypeName {
        ActionTypeName::new(A::PACKAGE, A::NAME)
    }
}

/// A CDR payload that could not be decoded.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    /// Shorter than the 4-byte encapsulation header.
    #[error("payload of {0} bytes is shorter than the 4-byte CDR encapsulation header")]
    TooShort(usize),
    /// An encapsulation other than plain CDR.
    #[error(
        "unsupported CDR encapsulation {0:02x} {1:02x}; expected 00 01 (little-endian) or 00 00 (big-endian)"
    )]
    Encapsulation(u8, u8),
    /// The body does not decode as the type.
    #[error("payload does not decode as {type_name}: {source}")]
    Body {
        /// The type expected.
        type_name: &'static str,
        /// The decoder's error.
        source: cdr_encoding::Error,
    },
    /// The value cannot be encoded.
    #[error("cannot encode: {0}")]
    Encode(cdr_encoding::Error),
}

/// The payload as ROS 2 sends it: `00 01 00 00` (CDR, little-endian) and
/// the body.
pub fn to_cdr<T: Serialize>(value: &T) -> Result<Vec<u8>, CdrError> {
    let body = cdr_encoding::to_vec::<T, byteorder::LittleEndian>(value).map_err(CdrError::Encode)?;
    let mut bytes = Vec::with_capacity(body.len() + 4);
    bytes.extend_from_slice(&[0, 1, 0, 0]);
    bytes.extend_from_slice(&body);
    Ok(bytes)
}

/// Decodes a payload with its encapsulation header; a malformed or
/// truncated payload is an error, never a panic.
pub fn from_cdr<T: RosMessage>(bytes: &[u8]) -> Result<T, CdrError> {
    if bytes.len() < 4 {
        return Err(CdrError::TooShort(bytes.len()));
    }
    let body = &bytes[4..];
    let decoded = match (bytes[0], bytes[1]) {
        (0, 1) => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        (0, 0) => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        (a, b) => return Err(CdrError::Encapsulation(a, b)),
    };
    decoded.map(|(v, _)| v).map_err(|source| CdrError::Body { type_name: T::TYPE_NAME, source })
}

/// Deterministic sample values, different for each `k`, for tests that
/// compare encodings with independent implementations.
#[cfg(feature = "samples")]
pub trait Sample {
    /// A value derived from `k`.
    fn sample(k: u64) -> Self;
}

#[cfg(feature = "samples")]
mod samples {
    use super::Sample;

    macro_rules! integer {
        ($($t:ty),*) => {$(
            impl Sample for $t {
                fn sample(k: u64) -> Self {
                    // Cover the sign bit and the high bytes as well as small values.
                    let v = k.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 17;
                    v as $t
                }
            }
        )*};
    }
    integer!(u8, i8, u16, i16, u32, i32, u64, i64);

    impl Sample for bool {
        fn sample(k: u64) -> Self {
            k % 2 == 1
        }
    }
    impl Sample for f64 {
        fn sample(k: u64) -> Self {
            // Exact in binary, negative half of the time.
            ((k % 4001) as f64 - 2000.0) * 0.125
        }
    }
    impl Sample for f32 {
        fn sample(k: u64) -> Self {
            ((k % 401) as f32 - 200.0) * 0.25
        }
    }
    impl Sample for String {
        fn sample(k: u64) -> Self {
            // Lengths that exercise the alignment after a string, and UTF-8.
            ["", "a", "bubble_1", "move_forward", "ünïcødé ✓"][(k % 5) as usize].repeat(1 + (k % 3) as usize)
        }
    }
    impl<T: Sample> Sample for Vec<T> {
        fn sample(k: u64) -> Self {
            (0..k % 4).map(|i| T::sample(k.wrapping_mul(7).wrapping_add(i))).collect()
        }
    }
    impl<T: Sample, const N: usize> Sample for [T; N] {
        fn sample(k: u64) -> Self {
            std::array::from_fn(|i| T::sample(k.wrapping_add(i as u64)))
        }
    }
}

#[cfg(test)]
mod tests;
