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
/// tests run at the same time, unless their process ids meet modulo 11.
/// The ids stay from 10 to 97: above 101 ROS 2 warns that the ports of a
/// domain may clash with others' on Linux.
pub fn domain(test: u16) -> u16 {
    (std::process::id() % 11) as u16 * 8 + test % 8 + 10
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
    let mut command = Command::new(perpetua());
    command.args(args);
    spawn_on(command, domain, "LOCALHOST")
}

/// Spawns `command` on `domain` with ROS 2's discovery range `range`
/// (LOCALHOST or SUBNET), its log on the test's stderr; it gets SIGTERM if
/// the test process dies.
pub fn spawn_on(mut command: Command, domain: u16, range: &str) -> Process {
    // A test binary killed (a timeout, Ctrl-C) does not drop its processes:
    // they would go on publishing on its domains, which a later binary may
    // reuse.
    perpetua::die_with_parent(&mut command);
    let child = command
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", range)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap_or_else(|e| panic!("{command:?} does not start: {e}"));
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
    test_node_and_participant(domain, name).0
}

/// A test node, and its DDS participant (its discovery and status events).
pub fn test_node_and_participant(
    domain: u16,
    name: &str,
) -> (Node, ros2_client::dds::rustdds::DomainParticipant) {
    let dp = DomainParticipantBuilder::new(domain).with_only_networks([Ipv4Addr::LOCALHOST]).build().unwrap();
    let context = Context::from_domain_participant(dp.clone()).unwrap();
    let mut node = context.new_node(NodeName::new("/", name).unwrap(), NodeOptions::new()).unwrap();
    let spinner = node.spinner().unwrap();
    std::thread::spawn(move || smol::block_on(spinner.spin()));
    (node, dp)
}

/// A reader that keeps everything: reliable, transient-local, deep.
pub fn keep_all() -> QosProfile {
    QosProfile::publisher_default()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 10_000 })
}

/// A subscription to `topic` that keeps everything (`keep_all`).
pub fn subscribe_all<M>(node: &mut Node, topic: &str) -> ros2_client::Subscription<M>
where
    M: perpetua_msgs::RosMessage + serde::de::DeserializeOwned + 'static,
{
    let qos = keep_all();
    let t = node.create_topic(&name(topic), perpetua_msgs::ros2::message_type_name::<M>(), &qos).unwrap();
    node.create_subscription::<M>(&t, Some(qos)).unwrap()
}

/// The Python of the independent readers and peers: PERPETUA_PYTHON, set
/// by tests/run.sh, or the .venv it makes.
pub fn python() -> PathBuf {
    match std::env::var("PERPETUA_PYTHON") {
        Ok(p) => p.into(),
        Err(_) => {
            let venv = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
            assert!(venv.exists(), "run `bash tests/run.sh`, which installs the Python packages into .venv");
            venv
        }
    }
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
pub fn until<T>(what: &str, secs: u64, f: impl FnMut() -> Option<T>) -> T {
    until_explained(what, secs, f, String::new)
}

/// [`until`], whose time-out message ends with what `explain` says then.
pub fn until_explained<T>(
    what: &str,
    secs: u64,
    mut f: impl FnMut() -> Option<T>,
    explain: impl FnOnce() -> String,
) -> T {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(v) = f() {
            return v;
        }
        if Instant::now() >= deadline {
            eprint!("{}", stacks_of_descendants());
            panic!("timed out after {secs} s waiting for {what}{}", explain());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// What every process this test started is doing: each one's command
/// line, and its threads' stacks (gdb, if installed; else each thread's
/// name and kernel wait channel). Printed when a wait times out, so that a
/// hang seen once in a hundred runs can be read afterwards.
pub fn stacks_of_descendants() -> String {
    use std::fmt::Write as _;
    // Every process with its parent, read once.
    let parent_of = |pid: u32| -> Option<u32> {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        // pid (comm) state ppid ...: the name may hold spaces, so read past
        // its closing parenthesis.
        stat[stat.rfind(')')? + 2..].split(' ').nth(1)?.parse().ok()
    };
    let parents: Vec<(u32, u32)> = std::fs::read_dir("/proc")
        .map(|d| {
            d.filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
                .filter_map(|pid| Some((pid, parent_of(pid)?)))
                .collect()
        })
        .unwrap_or_default();
    let mut family = vec![std::process::id()];
    let mut grew = true;
    while grew {
        grew = false;
        for &(pid, parent) in &parents {
            if !family.contains(&pid) && family.contains(&parent) {
                family.push(pid);
                grew = true;
            }
        }
    }
    let mut out = String::new();
    for &pid in &family[1..] {
        let command = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        let command = String::from_utf8_lossy(&command).replace('\0', " ");
        let _ = writeln!(out, "--- process {pid}: {command}");
        let gdb = Command::new("gdb")
            .args(["-p", &pid.to_string(), "-batch", "-nx", "-ex", "thread apply all bt 16"])
            .stdin(Stdio::null())
            .output();
        match gdb {
            Ok(o) if o.status.success() => out.push_str(&String::from_utf8_lossy(&o.stdout)),
            _ => {
                for task in std::fs::read_dir(format!("/proc/{pid}/task")).into_iter().flatten().flatten() {
                    let read = |f: &str| std::fs::read_to_string(task.path().join(f)).unwrap_or_default();
                    let _ = writeln!(
                        out,
                        "thread {:?}: {} waiting in {}",
                        task.file_name(),
                        read("comm").trim(),
                        read("wchan")
                    );
                }
            }
        }
    }
    out
}

/// Drains a subscription into `out`.
pub fn drain<M: serde::de::DeserializeOwned + 'static>(sub: &ros2_client::Subscription<M>, out: &mut Vec<M>) {
    while let Ok(Some((m, _))) = sub.take() {
        out.push(m);
    }
}

/// The rows of an episodes.csv without the two columns the DDS engine
/// cannot observe (off-target pops and failed moves are on no topic).
pub fn episodes_without_unobserved(path: &std::path::Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines().map(|l| l.split(',').map(str::to_owned).collect::<Vec<_>>());
    let header = lines.next().unwrap();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !["off_target_pops", "failed_moves"].contains(&header[i].as_str()))
        .collect();
    std::iter::once(header).chain(lines).map(|row| keep.iter().map(|&i| row[i].clone()).collect()).collect()
}

/// A q_htn episode of `duration` seconds from the in-process engine,
/// recorded as a bag under `dir`: its bag directory.
pub fn q_htn_bag(dir: &std::path::Path, duration: &str) -> PathBuf {
    let out = Command::new(perpetua())
        .args(["--duration", duration, "--algorithms", "q_htn", "--quiet", "--set"])
        .arg("experiment.start_points=[[-2.0, 0.0, 2.0], [-2.0, 1.0, 2.0]]")
        .arg("--bags")
        .arg(dir.join("bags"))
        .arg("--out")
        .arg(dir.join("results"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    dir.join("bags/q_htn_00")
}
