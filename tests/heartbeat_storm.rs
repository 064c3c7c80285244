//! RustDDS 0.15.1 answered every ACKNACK that asked for nothing with a
//! HEARTBEAT of its own whenever the reader had not yet acknowledged the
//! newest sample, the final flag set or not. That rule is for a reader
//! that asks for an answer, as a preemptive ACKNACK does (it has nothing
//! yet and does not know what the writer holds), but at a steady
//! rate the next sample is always on its way when the acknowledgement of
//! the last comes back: each such ACKNACK drew a HEARTBEAT, each HEARTBEAT
//! another ACKNACK. At real-time factor 100 the physics' pose writers sent
//! about as many lone HEARTBEATs as samples, and the action server
//! answered each (patches/rustdds/README.perpetua.md, the ninth change).
//!
//! The test writes a reliable topic at 20,000 samples a second (the
//! physics writes 10,000 poses a second at factor 100, and a loaded
//! machine makes the acknowledgements slow as a fast writer here does),
//! and counts on the wire (a packet
//! socket on loopback: it needs root or CAP_NET_RAW) the HEARTBEATs of the
//! user writer that came without a sample. What is left are the periodic
//! ones, ten a second while a reader is behind.

mod common;

use std::net::Ipv4Addr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ros2_client::dds::rustdds::{
    self,
    policy::{Durability, History, Reliability},
    DomainParticipantBuilder, QosPolicyBuilder, TopicKind,
};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Sample {
    n: u64,
    x: f64,
    y: f64,
    z: f64,
}

/// What the sniffer counted of the user writers' submessages.
#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    /// A user writer's DATA submessages.
    data: usize,
    /// Datagrams with a user writer's HEARTBEAT and no DATA.
    lone_heartbeats: usize,
    /// ACKNACK submessages to a user writer.
    acknacks: usize,
}

/// A packet socket on `lo` taking every IPv4 packet once (the received copy).
fn loopback_packet_socket() -> libc::c_int {
    let eth_p_ip = (libc::ETH_P_IP as u16).to_be();
    // SAFETY: plain socket calls on values made here; each result is checked.
    unsafe {
        let fd = libc::socket(libc::AF_PACKET, libc::SOCK_DGRAM, libc::c_int::from(eth_p_ip));
        assert!(
            fd >= 0,
            "packet socket: {} (this test reads loopback's packets: it needs root or CAP_NET_RAW)",
            std::io::Error::last_os_error()
        );
        let index = libc::if_nametoindex(c"lo".as_ptr());
        assert!(index > 0, "no loopback interface");
        let mut addr: libc::sockaddr_ll = std::mem::zeroed();
        addr.sll_family = libc::AF_PACKET as u16;
        addr.sll_protocol = eth_p_ip;
        addr.sll_ifindex = index as i32;
        let bound = libc::bind(
            fd,
            (&addr as *const libc::sockaddr_ll).cast(),
            std::mem::size_of::<libc::sockaddr_ll>() as u32,
        );
        assert_eq!(bound, 0, "bind to lo: {}", std::io::Error::last_os_error());
        // A large buffer, best effort: the sniffer reads as fast as it can.
        set_socket_option(fd, libc::SO_RCVBUFFORCE, &(16 << 20));
        // The sniffer's loop looks at its stop flag at least this often.
        let timeout = libc::timeval { tv_sec: 0, tv_usec: 100_000 };
        assert!(
            set_socket_option(fd, libc::SO_RCVTIMEO, &timeout),
            "SO_RCVTIMEO: {}",
            std::io::Error::last_os_error()
        );
        fd
    }
}

/// Sets socket option `name` of `fd` to `value`; whether it took it.
fn set_socket_option<T>(fd: libc::c_int, name: libc::c_int, value: &T) -> bool {
    // SAFETY: the value is a live `T` and its size is given with it.
    unsafe {
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            name,
            (value as *const T).cast(),
            std::mem::size_of::<T>() as u32,
        ) == 0
    }
}

/// Whether an entity id is a user-defined one (kind's two top bits 00).
fn user_entity(id: &[u8]) -> bool {
    id.len() == 4 && id[3] & 0xc0 == 0
}

/// Adds what one IPv4 packet carries to `counts` if it is RTPS to `ports`.
fn count_packet(packet: &[u8], ports: std::ops::Range<u16>, counts: &mut Counts) {
    if packet.len() < 20 || packet[0] >> 4 != 4 || packet[9] != 17 {
        return;
    }
    let udp = &packet[usize::from(packet[0] & 0x0f) * 4..];
    if udp.len() < 8 || !ports.contains(&u16::from_be_bytes([udp[2], udp[3]])) {
        return;
    }
    let rtps = &udp[8..];
    if rtps.len() < 20 || &rtps[..4] != b"RTPS" {
        return;
    }
    let (mut data, mut heartbeat) = (0, false);
    let mut at = 20;
    while at + 4 <= rtps.len() {
        let (id, little) = (rtps[at], rtps[at + 1] & 1 == 1);
        let length = [rtps[at + 2], rtps[at + 3]];
        let length =
            usize::from(if little { u16::from_le_bytes(length) } else { u16::from_be_bytes(length) });
        let body = &rtps[at + 4..(at + 4 + length).min(rtps.len())];
        match id {
            // DATA: extra flags, inline-QoS offset, reader id, writer id.
            0x15 if body.len() >= 12 && user_entity(&body[8..12]) => data += 1,
            // HEARTBEAT: reader id, writer id.
            0x07 if body.len() >= 8 && user_entity(&body[4..8]) => heartbeat = true,
            // ACKNACK: reader id, writer id.
            0x06 if body.len() >= 8 && user_entity(&body[4..8]) => counts.acknacks += 1,
            _ => {}
        }
        if length == 0 {
            break;
        }
        at += 4 + length;
    }
    counts.data += data;
    counts.lone_heartbeats += usize::from(heartbeat && data == 0);
}

#[test]
fn a_reliable_writer_at_a_steady_rate_sends_no_heartbeat_per_acknowledgement() {
    let domain = common::domain(0);
    // The domain's RTPS ports (RTPS 9.6.1.1: 7400 + 250 x domain, 250 of them).
    let first = 7400 + 250 * domain;
    let ports = first..first + 250;
    let participant = || {
        DomainParticipantBuilder::new(domain)
            .with_only_networks([Ipv4Addr::LOCALHOST])
            .build()
            .expect("a participant on loopback")
    };
    let (writer_side, reader_side) = (participant(), participant());
    // The physics' pose QoS (docs/graph.md, "Topics"): reliable, volatile, depth 10.
    let qos = QosPolicyBuilder::new()
        .reliability(Reliability::Reliable { max_blocking_time: rustdds::Duration::from_millis(100) })
        .history(History::KeepLast { depth: 10 })
        .durability(Durability::Volatile)
        .build();
    let topic = |dp: &rustdds::DomainParticipant| {
        dp.create_topic("heartbeat_storm".into(), "Sample".into(), &qos, TopicKind::NoKey).unwrap()
    };
    let writer = writer_side
        .create_publisher(&qos)
        .unwrap()
        .create_datawriter_no_key_cdr::<Sample>(&topic(&writer_side), None)
        .unwrap();
    let mut reader = reader_side
        .create_subscriber(&qos)
        .unwrap()
        .create_datareader_no_key_cdr::<Sample>(&topic(&reader_side), None)
        .unwrap();
    let sample = |n| Sample { n, x: 1.0, y: 2.0, z: 3.0 };
    // Matched once a sample written gets through.
    common::until("the reader takes a sample", 20, || {
        writer.write(sample(0), None).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        reader.take_next_sample().ok().flatten().map(|_| ())
    });

    let stop = Arc::new(AtomicBool::new(false));
    let sniffer = {
        let (stop, ports) = (stop.clone(), ports.clone());
        let fd = loopback_packet_socket();
        std::thread::spawn(move || {
            let mut counts = Counts::default();
            let mut buffer = vec![0u8; 65536];
            while !stop.load(Ordering::SeqCst) {
                // SAFETY: all zeroes is a valid `sockaddr_ll`.
                let mut from: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
                let mut from_len = std::mem::size_of::<libc::sockaddr_ll>() as u32;
                // SAFETY: the buffer and the address are ours, their sizes given.
                let n = unsafe {
                    libc::recvfrom(
                        fd,
                        buffer.as_mut_ptr().cast(),
                        buffer.len(),
                        0,
                        (&mut from as *mut libc::sockaddr_ll).cast(),
                        &mut from_len,
                    )
                };
                // On loopback each packet is seen leaving and arriving: count it once.
                if n > 0 && from.sll_pkttype != libc::PACKET_OUTGOING {
                    count_packet(&buffer[..n as usize], ports.clone(), &mut counts);
                }
            }
            // SAFETY: the socket is this thread's own.
            unsafe { libc::close(fd) };
            counts
        })
    };

    // 20,000 samples a second for 0.15 s, paced on the clock as the
    // physics paces its ticks; the reader takes what arrives meanwhile.
    const SAMPLES: u64 = 3000;
    const PERIOD_US: u64 = 50;
    let start = Instant::now();
    let mut taken = 0;
    for n in 1..=SAMPLES {
        let due = start + Duration::from_micros(PERIOD_US * n);
        while Instant::now() < due {
            while let Ok(Some(_)) = reader.take_next_sample() {
                taken += 1;
            }
            std::hint::spin_loop();
        }
        writer.write(sample(n), None).unwrap();
    }
    // The last samples and their acknowledgements.
    common::until("the reader has the last sample", 10, || {
        while let Ok(Some(s)) = reader.take_next_sample() {
            taken += 1;
            if s.value().n == SAMPLES {
                return Some(());
            }
        }
        None
    });
    stop.store(true, Ordering::SeqCst);
    let counts = sniffer.join().expect("the sniffer ran");
    eprintln!("{SAMPLES} samples written, {taken} taken; on the wire: {counts:?}");

    assert!(counts.data as u64 >= SAMPLES * 9 / 10, "the sniffer saw the samples: {counts:?}");
    assert!(counts.acknacks >= counts.data / 4, "the reader acknowledged them: {counts:?}");
    // Periodic HEARTBEATs come every 100 ms while a reader is behind: one or
    // two in 0.15 s. One per acknowledgement is thousands.
    assert!(
        counts.lone_heartbeats * 50 < counts.data,
        "{} HEARTBEATs without a sample for {} samples: {counts:?}",
        counts.lone_heartbeats,
        counts.data
    );
}
