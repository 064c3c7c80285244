//! RustDDS's discovery thread held its participant for a moment whenever
//! it announced it (SPDP). A participant whose last handle the application
//! dropped then ended on the discovery thread, whose shutdown joined that
//! very thread: std panicked ("failed to join thread: Resource deadlock
//! avoided"), seen once in the ten-run loop as a node left the graph; and
//! it stopped without its disposes. Both fixes are in patches/rustdds
//! (`DomainParticipantDisc::drop`; `Discovery::spdp_publish`, which now
//! holds no handle).

mod common;

use std::net::Ipv4Addr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use ros2_client::dds::rustdds::DomainParticipantBuilder;

/// The threads of this process now.
fn threads() -> usize {
    std::fs::read_dir("/proc/self/task").map_or(0, |d| d.count())
}

#[test]
fn a_participant_dropped_while_it_announces_itself_shuts_down_without_a_panic() {
    let panics = Arc::new(AtomicUsize::new(0));
    let counted = panics.clone();
    let report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        counted.fetch_add(1, Ordering::SeqCst);
        report(info);
    }));
    let before = threads();
    let domain = common::domain(0);
    // The first announcement comes 100 ms after the start; then, every
    // 200 us, the discovery thread announced (and held) its participant a
    // good part of the time: without the fixes some of these drops ended
    // on it.
    for _ in 0..10 {
        let participants: Vec<_> = (0..10)
            .map(|_| {
                DomainParticipantBuilder::new(domain)
                    .spdp_period(Duration::from_micros(200))
                    .with_only_networks([Ipv4Addr::LOCALHOST])
                    .build()
                    .expect("a participant on loopback")
            })
            .collect();
        std::thread::sleep(Duration::from_millis(120));
        for (i, dp) in participants.into_iter().enumerate() {
            std::thread::sleep(Duration::from_micros(50 + 37 * i as u64));
            drop(dp);
        }
    }
    // Each participant's threads end by themselves once it is gone.
    common::until("every participant's threads ended", 30, || (threads() == before).then_some(()));
    assert_eq!(panics.load(Ordering::SeqCst), 0, "no thread panicked");
}
