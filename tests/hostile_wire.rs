//! Datagrams crafted as an attacker would, sent to the RTPS ports of real
//! node processes (the action server and the physics) on loopback. Each
//! case was one datagram that killed a node or grew it by gigabytes with
//! RustDDS 0.15.1 as released (patches/rustdds/README.perpetua.md, the
//! receive path's bounds): a HEARTBEAT whose lastSN is 2^62, a GAP 2^40
//! numbers long, a DATA_FRAG whose sampleSize is 0xffffffff (from a matched
//! writer, and from nobody to the discovery reader), a NACK_FRAG for
//! fragment 0 and one whose bitmap starts at 0xfffffff0. Then a few
//! thousand mutations of them (bit flips, truncations, lengths, ids).
//!
//! After each, every node must still run, with its memory near where it
//! started, and still talk DDS: a fresh subscriber hears the action
//! server's latched state and the physics' poses. The test is its own
//! participant with a writer each node reads and a reader of what each
//! writes, so that its datagrams come from endpoints the nodes matched.

mod common;

use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::time::Duration;

use common::*;
use perpetua_msgs::geometry_msgs::msg::{PointStamped, PoseStamped};
use perpetua_msgs::perpetua_msgs::msg::UavState;
use perpetua_msgs::ros2::message_type_name;
use ros2_client::dds::rustdds::GUID;
use ros2_client::Node;

/// A node under attack: its process and the RTPS endpoints it matched.
struct Target {
    name: &'static str,
    process: Process,
    /// The node's user-traffic unicast port (its discovery port is one below).
    port: u16,
}

impl Target {
    fn rss_kib(&self) -> u64 {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.process.0.id()))
            .unwrap_or_else(|e| panic!("{} is gone: {e}", self.name));
        status
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .expect("VmRSS in /proc/PID/status")
    }

    fn alive(&mut self) -> bool {
        matches!(self.process.0.try_wait(), Ok(None))
    }
}

/// A datagram and the port it goes to.
type Datagram = (Vec<u8>, u16);

/// An RTPS message: the header with `prefix`, then `submessages`.
fn rtps(prefix: &[u8], submessages: &[Vec<u8>]) -> Vec<u8> {
    let mut m = b"RTPS".to_vec();
    m.extend_from_slice(&[2, 3, 0x01, 0x12]);
    m.extend_from_slice(&prefix[..12]);
    for s in submessages {
        m.extend_from_slice(s);
    }
    m
}

/// A little-endian submessage: id, flags (the endianness bit added), body.
fn submessage(id: u8, flags: u8, body: &[u8]) -> Vec<u8> {
    let mut s = vec![id, flags | 1];
    s.extend_from_slice(&(body.len() as u16).to_le_bytes());
    s.extend_from_slice(body);
    s
}

/// A sequence number as RTPS writes it: high i32, low u32.
fn sn(n: i64) -> [u8; 8] {
    let mut b = [0; 8];
    b[..4].copy_from_slice(&((n >> 32) as i32).to_le_bytes());
    b[4..].copy_from_slice(&(n as u32).to_le_bytes());
    b
}

fn entity(guid: &GUID) -> [u8; 4] {
    guid.to_bytes()[12..].try_into().unwrap()
}

fn heartbeat(reader: [u8; 4], writer: [u8; 4], first: i64, last: i64, count: i32) -> Vec<u8> {
    let body = [&reader[..], &writer, &sn(first), &sn(last), &count.to_le_bytes()].concat();
    submessage(0x07, 0, &body)
}

fn gap(reader: [u8; 4], writer: [u8; 4], start: i64, list_base: i64) -> Vec<u8> {
    let body = [&reader[..], &writer, &sn(start), &sn(list_base), &0u32.to_le_bytes()].concat();
    submessage(0x08, 0, &body)
}

fn data_frag(reader: [u8; 4], writer: [u8; 4], writer_sn: i64, sample_size: u32) -> Vec<u8> {
    let mut body = vec![0, 0, 28, 0]; // extra flags, octetsToInlineQos
    body.extend_from_slice(&reader);
    body.extend_from_slice(&writer);
    body.extend_from_slice(&sn(writer_sn));
    body.extend_from_slice(&1u32.to_le_bytes()); // fragmentStartingNum
    body.extend_from_slice(&1u16.to_le_bytes()); // fragmentsInSubmessage
    body.extend_from_slice(&1024u16.to_le_bytes()); // fragmentSize
    body.extend_from_slice(&sample_size.to_le_bytes());
    body.extend_from_slice(&[0x00, 0x01, 0, 0]); // CDR_LE encapsulation
    body.extend(std::iter::repeat_n(0xab, 1020));
    submessage(0x16, 0, &body)
}

fn nack_frag(reader: [u8; 4], writer: [u8; 4], writer_sn: i64, base: u32, count: i32) -> Vec<u8> {
    let body = [
        &reader[..],
        &writer,
        &sn(writer_sn),
        &base.to_le_bytes(),
        &1u32.to_le_bytes(),
        &0x8000_0000u32.to_le_bytes(),
        &count.to_le_bytes(),
    ]
    .concat();
    submessage(0x12, 0, &body)
}

/// The loopback port among an endpoint's unicast locators.
fn port_of<L: Copy + Into<SocketAddr>>(locators: &[L]) -> Option<u16> {
    locators
        .iter()
        .map(|&l| l.into())
        .find(|a: &SocketAddr| a.ip().is_loopback() && a.is_ipv4())
        .map(|a| a.port())
}

/// The node's reader of `topic` as discovered: its GUID and port.
fn remote_reader(dp: &ros2_client::dds::rustdds::DomainParticipant, topic: &str, not: GUID) -> (GUID, u16) {
    until(&format!("the node's reader of {topic} discovered"), 30, || {
        dp.discovered_readers().into_iter().find_map(|r| {
            let guid = r.reader_proxy.remote_reader_guid;
            (r.subscription_topic_data.topic_name() == topic && guid.prefix != not.prefix)
                .then(|| port_of(&r.reader_proxy.unicast_locator_list).map(|p| (guid, p)))
                .flatten()
        })
    })
}

/// The node's writer of `topic` as discovered.
fn remote_writer(dp: &ros2_client::dds::rustdds::DomainParticipant, topic: &str, not: GUID) -> GUID {
    until(&format!("the node's writer of {topic} discovered"), 30, || {
        dp.discovered_writers().into_iter().find_map(|w| {
            let guid = w.writer_proxy.remote_writer_guid;
            (w.publication_topic_data.topic_name() == topic && guid.prefix != not.prefix).then_some(guid)
        })
    })
}

/// Every node still talks DDS (a fresh subscriber gets the action
/// server's latched state and a pose), and for a while after that runs
/// within `limit_kib` of memory: what a bad datagram did took a second or
/// two to show (a vector pushed to by the gigabyte, a map filled).
fn assert_healthy(node: &mut Node, targets: &mut [Target], limit_kib: u64, after: &str) {
    let state = subscribe_all::<UavState>(node, "/uav_0");
    until(&format!("the action server's state after {after}"), 20, || state.take().ok().flatten());
    let t =
        node.create_topic(&name("/uav_0/pose"), message_type_name::<PoseStamped>(), &volatile(10)).unwrap();
    let poses = node.create_subscription::<PoseStamped>(&t, Some(volatile(10))).unwrap();
    until(&format!("a pose from the physics after {after}"), 20, || poses.take().ok().flatten());
    // Watched, not waited on: 1.5 s of samples of each node's state.
    for _ in 0..15 {
        for t in targets.iter_mut() {
            assert!(t.alive(), "{} died after {after}", t.name);
            let rss = t.rss_kib();
            assert!(rss < limit_kib, "{} grew to {rss} KiB after {after} (limit {limit_kib} KiB)", t.name);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// A small deterministic generator for the mutations (xorshift64*).
struct Mutator(u64);

impl Mutator {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    /// A copy of `m` with one of: bit flips, a truncation, a submessage
    /// length or id replaced, a word of the body set to an extreme.
    fn mutate(&mut self, m: &[u8]) -> Vec<u8> {
        let mut out = m.to_vec();
        match self.below(5) {
            0 => {
                for _ in 0..1 + self.below(8) {
                    let i = self.below(out.len());
                    out[i] ^= 1 << self.below(8);
                }
            }
            1 => out.truncate(self.below(out.len())),
            2 if out.len() > 24 => {
                let length = [0u16, 1, 3, 0xffff, 0x7fff, self.next() as u16][self.below(6)];
                out[22..24].copy_from_slice(&length.to_le_bytes());
            }
            3 if out.len() > 21 => out[20] = self.next() as u8,
            _ if out.len() > 32 => {
                let word = [0u32, 1, 0xffff_ffff, 0x8000_0000, 0x7fff_ffff][self.below(5)];
                let i = 24 + self.below((out.len() - 28) / 4) * 4;
                out[i..i + 4].copy_from_slice(&word.to_le_bytes());
            }
            _ => out.truncate(20),
        }
        out
    }
}

#[test]
fn crafted_and_mutated_datagrams_do_not_kill_or_bloat_a_node() {
    let domain = domain(0);
    let server = node_process(domain, "action_server", &["-p", "uavs:=1"]);
    let physics =
        node_process(domain, "physics", &["-p", "starts:=[-2.0, 1.0, 3.0]", "-p", "real_time_factor:=5.0"]);
    let (mut node, dp) = test_node_and_participant(domain, "vandal");

    // A writer each node reads (the physics' poses for the action server,
    // a setpoint for the physics) and a reader of the action server's state.
    let t =
        node.create_topic(&name("/uav_0/pose"), message_type_name::<PoseStamped>(), &volatile(10)).unwrap();
    let pose_writer = node.create_publisher::<PoseStamped>(&t, None).unwrap();
    let t = node
        .create_topic(&name("/uav_0/setpoint"), message_type_name::<PointStamped>(), &keep_all())
        .unwrap();
    let setpoint_writer = node.create_publisher::<PointStamped>(&t, None).unwrap();
    let state = subscribe_all::<UavState>(&mut node, "/uav_0");
    until("the action server's state", 30, || state.take().ok().flatten());
    let me = pose_writer.guid();
    let (server_pose_reader, server_port) = remote_reader(&dp, "rt/uav_0/pose", me);
    let (physics_setpoint_reader, physics_port) = remote_reader(&dp, "rt/uav_0/setpoint", me);
    let server_state_writer = remote_writer(&dp, "rt/uav_0", me);
    smol::block_on(pose_writer.wait_for_subscription(&node));
    smol::block_on(setpoint_writer.wait_for_subscription(&node));

    let mut targets = [
        Target { name: "action_server", process: server, port: server_port },
        Target { name: "physics", process: physics, port: physics_port },
    ];
    let warm_kib = targets.iter().map(Target::rss_kib).max().unwrap();
    // Twice the larger node's warm-up memory, and at least 64 MiB more than
    // it: what one datagram did was gigabytes.
    let limit_kib = (2 * warm_kib).max(warm_kib + 64 * 1024);
    assert_healthy(&mut node, &mut targets, limit_kib, "the warm-up");

    let socket = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
    let send = |datagram: &[u8], port: u16| {
        let _ = socket.send_to(datagram, SocketAddr::from((Ipv4Addr::LOCALHOST, port)));
    };
    let prefix = me.to_bytes();
    let stranger = [0x5a; 12];
    let spdp_reader = [0x00, 0x01, 0x00, 0xc7];
    let spdp_writer = [0x00, 0x01, 0x00, 0xc2];
    let (pose_w, setpoint_w, state_r) =
        (entity(&pose_writer.guid()), entity(&setpoint_writer.guid()), entity(&state.guid()));
    let (server_r, physics_r, server_w) =
        (entity(&server_pose_reader), entity(&physics_setpoint_reader), entity(&server_state_writer));

    // Each case: its name and its datagrams, each with its port.
    let cases: Vec<(&str, Vec<Datagram>)> = vec![
        (
            "a HEARTBEAT with lastSN 2^62",
            vec![
                (rtps(&prefix, &[heartbeat(server_r, pose_w, 1, 1 << 62, 1_000)]), server_port),
                (rtps(&prefix, &[heartbeat(physics_r, setpoint_w, 1, 1 << 62, 1_000)]), physics_port),
            ],
        ),
        (
            "a GAP 2^40 sequence numbers long",
            vec![
                (rtps(&prefix, &[gap(server_r, pose_w, 2_000, 1 << 40)]), server_port),
                (rtps(&prefix, &[gap(physics_r, setpoint_w, 2_000, 1 << 40)]), physics_port),
            ],
        ),
        (
            "a DATA_FRAG of sampleSize 0xffffffff from a matched writer",
            vec![
                (rtps(&prefix, &[data_frag(server_r, pose_w, 1 << 41, u32::MAX)]), server_port),
                (rtps(&prefix, &[data_frag(physics_r, setpoint_w, 1 << 41, u32::MAX)]), physics_port),
            ],
        ),
        (
            "DATA_FRAGs of sampleSize 0xffffffff from nobody to the discovery reader",
            targets
                .iter()
                .flat_map(|t| [t.port - 1, t.port])
                .map(|port| (rtps(&stranger, &[data_frag(spdp_reader, spdp_writer, 1, u32::MAX)]), port))
                .collect(),
        ),
        (
            // Within the nodes' largest sample (4 MiB), so that it is the
            // matched-writer check that drops them; 40 writers' 3 MiB
            // zero-filled were 120 MiB before.
            "DATA_FRAGs of 3 MiB samples from 40 writers nobody matched",
            (1..=40)
                .map(|n| (rtps(&stranger, &[data_frag(server_r, [0, 0, n, 0x03], 1, 3 << 20)]), server_port))
                .collect(),
        ),
        (
            "a NACK_FRAG for fragment 0",
            vec![(rtps(&prefix, &[nack_frag(state_r, server_w, 1, 0, 1_000)]), server_port)],
        ),
        (
            "a NACK_FRAG whose bitmap starts at 0xfffffff0",
            vec![(rtps(&prefix, &[nack_frag(state_r, server_w, 1, 0xffff_fff0, 1_001)]), server_port)],
        ),
    ];
    for (what, datagrams) in &cases {
        for (datagram, port) in datagrams {
            send(datagram, *port);
        }
        assert_healthy(&mut node, &mut targets, limit_kib, what);
    }

    // Mutations of every case, to both nodes, 20,000 datagrams in all.
    let mut mutator = Mutator(0x9e37_79b9_7f4a_7c15);
    let all: Vec<&Vec<u8>> = cases.iter().flat_map(|(_, d)| d.iter().map(|(m, _)| m)).collect();
    for i in 0..20_000 {
        let original = all[mutator.below(all.len())];
        let datagram = mutator.mutate(original);
        let port = targets[i % 2].port - (mutator.below(2) as u16);
        send(&datagram, port);
        if i % 500 == 499 {
            // Paced, so that the nodes' receive buffers take them all.
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    assert_healthy(&mut node, &mut targets, limit_kib, "20,000 mutated datagrams");
}

/// The node processes a launch started: (pid, its `__node:=` name).
fn launched_nodes(launch: u32) -> Vec<(u32, String)> {
    let children =
        std::fs::read_to_string(format!("/proc/{launch}/task/{launch}/children")).unwrap_or_default();
    children
        .split_whitespace()
        .filter_map(|p| p.parse::<u32>().ok())
        .filter_map(|pid| {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
            let args = String::from_utf8_lossy(&cmdline).into_owned();
            let name = args.split('\0').find_map(|a| a.strip_prefix("__node:=").map(str::to_owned))?;
            Some((pid, name))
        })
        .collect()
}

fn rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// How long the garbage lasts: PERPETUA_HOSTILE_SECONDS, else 60 s.
fn garbage_seconds() -> u64 {
    std::env::var("PERPETUA_HOSTILE_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(60)
}

#[test]
fn a_running_graph_keeps_deciding_under_a_minute_of_garbage_at_every_port() {
    use perpetua_msgs::perpetua_msgs::msg::LearningTelemetry;
    use perpetua_msgs::rosgraph_msgs::msg::Clock;
    use std::time::Instant;

    let domain = domain(1);
    let launch = start(domain, &["launch", "--respawn", "--rtf", "2", "--duration", "1000", "--no-record"]);
    let (mut node, dp) = test_node_and_participant(domain, "garbage_watch");
    let telemetry: Vec<_> = (0..2)
        .map(|u| subscribe_all::<LearningTelemetry>(&mut node, &format!("/uav_{u}/telemetry")))
        .collect();
    let t = node.create_topic(&name("/clock"), message_type_name::<Clock>(), &volatile(10)).unwrap();
    let clock = node.create_subscription::<Clock>(&t, Some(volatile(10))).unwrap();
    // Decisions per UAV and the latest simulated time, polled.
    let mut decisions = [0u64; 2];
    // Cells: the polling closure and the test's reset both reach them.
    let last_decision = [std::cell::Cell::new(Instant::now()), std::cell::Cell::new(Instant::now())];
    let longest_pause = [std::cell::Cell::new(Duration::ZERO), std::cell::Cell::new(Duration::ZERO)];
    let mut sim = 0.0f64;
    let mut poll = |decisions: &mut [u64; 2], sim: &mut f64| {
        for u in 0..2 {
            while let Ok(Some((m, _))) = telemetry[u].take() {
                decisions[u] = decisions[u].max(m.decisions);
                longest_pause[u].set(longest_pause[u].get().max(last_decision[u].get().elapsed()));
                last_decision[u].set(Instant::now());
            }
        }
        while let Ok(Some((c, _))) = clock.take() {
            *sim = sim.max(f64::from(c.clock.sec) + f64::from(c.clock.nanosec) * 1e-9);
        }
    };
    until("both UAVs deciding", 60, || {
        poll(&mut decisions, &mut sim);
        (decisions.iter().all(|&d| d > 0)).then_some(())
    });
    let nodes =
        until("the launch's four nodes", 30, || Some(launched_nodes(launch.0.id())).filter(|n| n.len() == 4));
    // Every port of every participant on the domain but ours: user and
    // discovery unicast (the discovery port is one below the user one).
    let me = ros2_client::dds::rustdds::RTPSEntity::guid(&dp).prefix;
    let mut ports: Vec<u16> = dp
        .discovered_readers()
        .into_iter()
        .filter(|r| r.reader_proxy.remote_reader_guid.prefix != me)
        .filter_map(|r| port_of(&r.reader_proxy.unicast_locator_list))
        .collect();
    ports.sort_unstable();
    ports.dedup();
    let ports: Vec<u16> = ports.iter().flat_map(|&p| [p - 1, p]).collect();
    assert!(ports.len() >= 8, "the four nodes' ports: {ports:?}");

    // Warm-up: the rate without garbage, over 10 s.
    let window = |decisions: &mut [u64; 2],
                  sim: &mut f64,
                  poll: &mut dyn FnMut(&mut [u64; 2], &mut f64),
                  secs: u64| {
        poll(decisions, sim);
        let (d0, s0, t0) = (*decisions, *sim, Instant::now());
        while t0.elapsed() < Duration::from_secs(secs) {
            poll(decisions, sim);
            std::thread::sleep(Duration::from_millis(10));
        }
        let wall = t0.elapsed().as_secs_f64();
        ([(decisions[0] - d0[0]) as f64 / wall, (decisions[1] - d0[1]) as f64 / wall], (*sim - s0) / wall)
    };
    let (rate0, sim_rate0) = window(&mut decisions, &mut sim, &mut poll, 10);
    let warm: Vec<u64> = nodes.iter().map(|(pid, _)| rss_kib(*pid).unwrap()).collect();

    // The garbage: 1500 datagrams a second, mutations of crafted cases and
    // random bytes, round the ports, from a thread of its own.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let sender = {
        let (stop, ports) = (stop.clone(), ports.clone());
        let seeds: Vec<Vec<u8>> = vec![
            rtps(&[0x5a; 12], &[heartbeat([0; 4], [0, 0, 1, 0x03], 1, 1 << 62, 7)]),
            rtps(&[0x5a; 12], &[gap([0; 4], [0, 0, 1, 0x03], 2, 1 << 40)]),
            rtps(&[0x5a; 12], &[data_frag([0, 1, 0, 0xc7], [0, 1, 0, 0xc2], 1, u32::MAX)]),
            rtps(&[0x5a; 12], &[nack_frag([0, 0, 1, 0x04], [0, 0, 1, 0x03], 1, 0xffff_fff0, 3)]),
        ];
        std::thread::spawn(move || {
            let socket = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
            let mut mutator = Mutator(0x0bad_5eed_0bad_5eed);
            let (start, mut sent) = (Instant::now(), 0u64);
            while !stop.load(std::sync::atomic::Ordering::SeqCst) {
                // 15 every 10 ms: 1500 a second.
                for _ in 0..15 {
                    let datagram = if mutator.below(4) == 0 {
                        (0..mutator.below(300)).map(|_| mutator.next() as u8).collect()
                    } else {
                        let seed = &seeds[mutator.below(seeds.len())];
                        mutator.mutate(seed)
                    };
                    let port = ports[sent as usize % ports.len()];
                    let _ = socket.send_to(&datagram, SocketAddr::from((Ipv4Addr::LOCALHOST, port)));
                    sent += 1;
                }
                let due = Duration::from_millis(sent / 15 * 10);
                if let Some(wait) = due.checked_sub(start.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
            (sent, start.elapsed())
        })
    };
    let peak = std::cell::RefCell::new(warm.clone());
    let mut watch = |decisions: &mut [u64; 2], sim: &mut f64| {
        poll(decisions, sim);
        for (i, (pid, name)) in nodes.iter().enumerate() {
            let rss = rss_kib(*pid).unwrap_or_else(|| panic!("{name} died under the garbage"));
            let mut peak = peak.borrow_mut();
            peak[i] = peak[i].max(rss);
            assert!(rss <= 2 * warm[i], "{name}: {rss} KiB under the garbage, warm-up {} KiB", warm[i]);
        }
    };
    for u in 0..2 {
        longest_pause[u].set(Duration::ZERO);
        last_decision[u].set(Instant::now());
    }
    let (rate, sim_rate) = window(&mut decisions, &mut sim, &mut watch, garbage_seconds());
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let (sent, took) = sender.join().unwrap();
    poll(&mut decisions, &mut sim);
    eprintln!(
        "garbage: {sent} datagrams in {:.1} s to {} ports; decisions/s {rate0:.2?} before, {rate:.2?} during; \
         simulated s/s {sim_rate0:.2} before, {sim_rate:.2} during; longest pause {:?}; \
         RSS KiB warm {warm:?}, peak {:?}",
        took.as_secs_f64(),
        ports.len(),
        [longest_pause[0].get(), longest_pause[1].get()],
        peak.borrow()
    );
    assert!(sent as f64 >= 1400.0 * took.as_secs_f64(), "{sent} datagrams in {took:?}");
    // No node died: the same four processes.
    assert_eq!(launched_nodes(launch.0.id()), nodes, "a node was started again under the garbage");
    for u in 0..2 {
        assert!(
            rate[u] >= 0.8 * rate0[u],
            "UAV {u}: {:.2} decisions/s under the garbage, {:.2} before",
            rate[u],
            rate0[u]
        );
        let pause = longest_pause[u].get();
        assert!(pause <= Duration::from_secs(10), "UAV {u} paused {pause:?}");
    }
    assert!(
        sim_rate >= 0.8 * sim_rate0,
        "simulated time {sim_rate:.2} s/s under the garbage, {sim_rate0:.2} before"
    );
}
