//! What the integration tests share: their own DDS domain each, node
//! processes started for real, and a test participant on loopback.
#![allow(dead_code)]

use std::net::Ipv4Addr;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::qos::{Durability, History};
use ros2_client::{Context, Name, Node, NodeName, NodeOptions, QosProfile};

/// A domain id for test number `test` (0 to 7) of a test binary: tests
/// running in parallel do not hear each other, nor another checkout's
/// tests run at the same time, unless their process ids meet modulo 25.
pub fn domain(test: u16) -> u16 {
    (std::process::id() % 25) as u16 * 8 + test % 8 + 10
}

/// The perpetua executable.
pub fn perpetua() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_perpetua"))
}

/// A node or launch process, killed when dropped.
pub struct Process(pub Child);

impl Drop for Process {
    fn drop(&mut self) {
        // SIGINT first, so that a launcher stops its nodes and a recorder
        // finishes its bag; SIGKILL if it does not end in a few seconds.
        if let Ok(None) = self.0.try_wait() {
            unsafe { libc::kill(self.0.id() as i32, libc::SIGINT) };
            let deadline = Instant::now() + Duration::from_secs(8);
            while let Ok(None) = self.0.try_wait() {
                if Instant::now() > deadline {
                    let _ = self.0.kill();
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        let _ = self.0.wait();
    }
}

/// Starts `perpetua <args>` on `domain`, loopback only.
pub fn start(domain: u16, args: &[&str]) -> Process {
    let child = Command::new(perpetua())
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("perpetua starts");
    Process(child)
}

/// Starts one node program with `--ros-args` and `ros_args`.
pub fn node_process(domain: u16, name: &str, ros_args: &[&str]) -> Process {
    let mut args = vec!["node", name, "--ros-args"];
    args.extend_from_slice(ros_args);
    start(domain, &args)
}

/// A test participant on `domain`, loopback only.
pub fn test_node(domain: u16, name: &str) -> Node {
    let dp = DomainParticipantBuilder::new(domain).with_only_networks([Ipv4Addr::LOCALHOST]).build().unwrap();
    let context = Context::from_domain_participant(dp).unwrap();
    let mut node = context.new_node(NodeName::new("/", name).unwrap(), NodeOptions::new()).unwrap();
    let spinner = node.spinner().unwrap();
    std::thread::spawn(move || smol::block_on(spinner.spin()));
    node
}

/// A reader that keeps everything: reliable, transient-local, deep.
pub fn keep_all() -> QosProfile {
    QosProfile::publisher_default()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 10_000 })
}

/// Reliable, volatile.
pub fn volatile(depth: usize) -> QosProfile {
    QosProfile::publisher_default().durability(Durability::Volatile).history(History::KeepLast { depth })
}

/// A ROS 2 name.
pub fn name(full: &str) -> Name {
    Name::parse(full).unwrap()
}

/// Polls `f` until it gives a value or `secs` pass.
pub fn until<T>(what: &str, secs: u64, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out after {secs} s waiting for {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Drains a subscription into `out`.
pub fn drain<M: serde::de::DeserializeOwned + 'static>(sub: &ros2_client::Subscription<M>, out: &mut Vec<M>) {
    while let Ok(Some((m, _))) = sub.take() {
        out.push(m);
    }
}
