//! Corrupted copies of a real bag through `bag info`, `bag recover` and the
//! reader: a bag is untrusted input. Each damage is named by its offset and
//! the file; nothing panics; `bag recover` keeps every intact chunk before
//! and after the damage and holds only the original's messages, bit for
//! bit; a file that is not a complete bag is never shown as one; `replay`
//! skips a jump in the bag's times instead of sleeping through it.

mod common;

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use perpetua_graph::bag;

/// The top-level records of an MCAP file: (offset, opcode, length).
fn records(bytes: &[u8]) -> Vec<(usize, u8, u64)> {
    let mut out = Vec::new();
    let mut at = 8;
    while at + 9 <= bytes.len() {
        let length = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap());
        out.push((at, bytes[at], length));
        at += 9 + length as usize;
    }
    out
}

/// `perpetua bag <args>`: status, stdout, stderr.
fn bag_cli(args: &[&Path]) -> (bool, String, String) {
    let mut command = Command::new(common::perpetua());
    command.arg("bag");
    for a in args {
        command.arg(a);
    }
    let out = command.output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

type Messages = Vec<(String, u64, Vec<u8>)>;

fn messages(c: &bag::BagContents) -> Messages {
    c.messages.iter().map(|(t, time, data)| (c.topics[*t].name.clone(), *time, data.clone())).collect()
}

/// Writes `bytes` as the bag file `name` in `dir`; its path.
fn copy(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(format!("{name}.mcap"));
    std::fs::write(&path, bytes).unwrap();
    path
}

#[test]
fn damaged_bags_are_named_by_offset_recovered_around_the_damage_and_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let file = bag::mcap_file(&common::q_htn_bag(dir.path(), "60")).unwrap();
    let bytes = std::fs::read(&file).unwrap();
    let full = bag::read(&file).unwrap();
    assert!(full.complete && full.damage.is_empty());
    let all = messages(&full);
    let known: HashSet<&(String, u64, Vec<u8>)> = all.iter().collect();
    let chunks: Vec<(usize, u64)> =
        records(&bytes).into_iter().filter(|r| r.1 == 0x06).map(|(at, _, len)| (at, len)).collect();
    assert!(chunks.len() >= 6, "{} chunks", chunks.len());

    // What recover keeps of a damaged copy: only the original's messages,
    // and every one of the chunks left intact.
    let check_recovered = |name: &str, damaged: &Path, at_least: usize| {
        let out = dir.path().join(format!("{name}_recovered"));
        let (ok, _, stderr) = bag_cli(&[Path::new("recover"), damaged, &out]);
        assert!(ok, "recover {name}: {stderr}");
        let fixed = bag::read(&out).unwrap();
        assert!(fixed.complete, "{name}: the recovered bag is complete");
        let got = messages(&fixed);
        assert!(got.iter().all(|m| known.contains(m)), "{name}: a message that is not the original's");
        assert!(got.len() >= at_least, "{name}: {} of at least {at_least} messages kept", got.len());
        got.len()
    };

    // 4 bytes flipped inside the middle chunk: its CRC fails.
    let (mid, mid_len) = chunks[chunks.len() / 2];
    let mut flipped = bytes.clone();
    for i in 0..4 {
        flipped[mid + 9 + mid_len as usize / 2 + i] ^= 0x5a;
    }
    let flipped = copy(dir.path(), "flipped", &flipped);
    let (ok, stdout, stderr) = bag_cli(&[Path::new("info"), &flipped]);
    assert!(!ok, "bag info of a damaged bag exits non-zero");
    assert!(stdout.contains(&format!("Damaged:           offset {mid}:")), "{stdout}");
    assert!(
        stderr.contains(&flipped.display().to_string()) && stderr.contains(&format!("offset {mid}")),
        "{stderr}"
    );
    let c = bag::read(&flipped).unwrap();
    let lost_one_chunk = all.len() - c.messages.len();
    assert!(lost_one_chunk > 0 && lost_one_chunk < all.len() / 3, "lost {lost_one_chunk} of {}", all.len());
    // Messages of the chunks after the damaged one are kept.
    let last_time = all.last().unwrap().1;
    assert!(c.messages.iter().any(|m| m.1 == last_time), "the last chunk's messages are kept");
    check_recovered("flipped", &flipped, all.len() - lost_one_chunk);

    // A chunk that says it decompresses to 0 bytes: damage, not a silent loss.
    let mut zero = bytes.clone();
    let (first, _) = chunks[1];
    zero[first + 9 + 16..first + 9 + 24].copy_from_slice(&0u64.to_le_bytes());
    let zero = copy(dir.path(), "zero_size", &zero);
    let c = bag::read(&zero).unwrap();
    assert!(!c.damage.is_empty() && c.damage[0].offset == first as u64, "{:?}", c.damage);

    // A record length of 2^64 - 1 (a MessageIndex after the first chunk).
    let index = records(&bytes).into_iter().find(|r| r.1 == 0x07).expect("a MessageIndex record").0;
    let mut huge = bytes.clone();
    huge[index + 1..index + 9].copy_from_slice(&u64::MAX.to_le_bytes());
    let huge = copy(dir.path(), "huge_length", &huge);
    let c = bag::read(&huge).unwrap();
    assert_eq!(c.damage.first().map(|d| d.offset), Some(index as u64), "{:?}", c.damage);
    assert_eq!(c.messages.len(), all.len(), "the chunks after it are read on");

    // 512 zeroed bytes from the middle of the file.
    let mut zeroed = bytes.clone();
    let from = bytes.len() / 2;
    zeroed[from..from + 512].fill(0);
    let zeroed = copy(dir.path(), "zeroed", &zeroed);
    let c = bag::read(&zeroed).unwrap();
    assert!(!c.damage.is_empty());
    assert!(c.messages.iter().any(|m| m.1 == last_time), "read on after the zeroed bytes");
    check_recovered("zeroed", &zeroed, c.messages.len());

    // The magic alone, and a file cut in a chunk: never complete.
    let magic = copy(dir.path(), "magic", &bytes[..8]);
    let (ok, stdout, _) = bag_cli(&[Path::new("info"), &magic]);
    assert!(ok && stdout.contains("Torn:") && stdout.contains("Messages:          0"), "{stdout}");
    assert!(!bag::read(&magic).unwrap().complete);
    let not_a_bag = copy(dir.path(), "text", b"this is not a bag");
    let (ok, _, stderr) = bag_cli(&[Path::new("info"), &not_a_bag]);
    assert!(!ok && stderr.contains("not an MCAP file") && stderr.contains("text.mcap"), "{stderr}");

    // Blind mutations: flips, zeroed runs, cuts, extreme lengths. Nothing
    // panics, and recover keeps only the original's messages.
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = |n: usize| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % n as u64) as usize
    };
    let started = Instant::now();
    for case in 0..60 {
        let mut m = bytes.clone();
        match case % 4 {
            0 => (0..8).for_each(|_| {
                let i = next(m.len());
                m[i] ^= 1 << next(8);
            }),
            1 => {
                let i = next(m.len() - 64);
                m[i..i + 64].fill(0);
            }
            2 => m.truncate(8 + next(m.len() - 8)),
            _ => {
                let r = records(&bytes);
                let (at, _, _) = r[next(r.len())];
                m[at + 1..at + 9].copy_from_slice(&[u64::MAX, 1 << 60, 0, 1][next(4)].to_le_bytes());
            }
        }
        let damaged = copy(dir.path(), "mutated", &m);
        let c = bag::read(&damaged).unwrap();
        assert!(messages(&c).iter().all(|x| known.contains(x)), "case {case}: a message not the original's");
        if case % 10 == 0 {
            check_recovered(&format!("mutated_{case}"), &damaged, c.messages.len());
        }
    }
    eprintln!("60 mutated bags read in {:.1} s", started.elapsed().as_secs_f64());
}

#[test]
fn replay_skips_a_jump_in_the_bags_times_instead_of_sleeping_through_it() {
    use perpetua_graph::bag::{BagClock, BagWriter, Qos, TopicSpec};
    use perpetua_msgs::rosgraph_msgs::msg::Clock;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("jump");
    let spec = TopicSpec::of::<Clock>("/clock", Qos { transient_local: false, depth: 10 });
    let mut writer = BagWriter::create(&out, vec![spec], Some(BagClock::Simulated)).unwrap();
    for t in [0, 100_000_000, i64::MAX as u64] {
        writer.write_message(0, t, &Clock::default()).unwrap();
    }
    writer.finish().unwrap();
    let domain = common::domain(1);
    let started = Instant::now();
    let mut replay = Command::new(common::perpetua());
    // A replay that sleeps through the jump must not outlive the test.
    perpetua::die_with_parent(&mut replay);
    let mut child = replay
        .arg("replay")
        .arg(&out)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Its own 2 s before and after, not 292 years: killed past a minute.
    let status = common::until("replay's end", 60, || child.try_wait().unwrap());
    let replay = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&replay.stderr);
    assert!(status.success(), "{stderr}");
    assert!(stderr.contains("the jump is skipped") && stderr.contains("published 3 messages"), "{stderr}");
    eprintln!("replay took {:.1} s", started.elapsed().as_secs_f64());
}
