//! Where a decision's wall time goes: each node stamps the steps of a
//! decision as they happen (the physics' tick, the pose at the action
//! server, the result, the controller's goal, the setpoint), and
//! `perpetua bench --dds` lines them up across the processes.
//!
//! Off unless [`ENV`] names a directory. The stamps are kept in memory
//! (a push under a lock, some 15,000 a second at real-time factor 100, so
//! the measurement does not load the graph it measures) and written, one
//! file per process, when the node leaves the graph
//! ([`crate::runtime::RosNode`]'s drop). The clock is the system's real
//! time, the one clock all processes of the machine share.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};
use std::time::{SystemTime, UNIX_EPOCH};

/// The environment variable naming the directory of the stamp files.
pub const ENV: &str = "PERPETUA_HOP_TRACE";

/// A step of a decision, in the order a decision takes them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Step {
    /// The physics published the tick at simulated time `t` (its poses).
    Tick,
    /// The action server took UAV `uav`'s pose of the tick at `t`.
    PoseIn,
    /// The action server released the result of UAV `uav`'s move, ended
    /// at `t`, to the result requests waiting for it.
    ResultOut,
    /// UAV `uav`'s controller took the result of its move, ended at `t`.
    ResultIn,
    /// The controller decided and made its next goal request.
    GoalOut,
    /// The action server took UAV `uav`'s goal.
    GoalIn,
    /// The action server published UAV `uav`'s setpoint.
    SetpointOut,
    /// The physics took UAV `uav`'s setpoint.
    SetpointIn,
}

impl Step {
    /// Every step, in the order a decision takes them.
    pub const ALL: [Step; 8] = [
        Step::Tick,
        Step::PoseIn,
        Step::ResultOut,
        Step::ResultIn,
        Step::GoalOut,
        Step::GoalIn,
        Step::SetpointOut,
        Step::SetpointIn,
    ];

    fn name(self) -> &'static str {
        match self {
            Step::Tick => "tick",
            Step::PoseIn => "pose_in",
            Step::ResultOut => "result_out",
            Step::ResultIn => "result_in",
            Step::GoalOut => "goal_out",
            Step::GoalIn => "goal_in",
            Step::SetpointOut => "setpoint_out",
            Step::SetpointIn => "setpoint_in",
        }
    }

    fn parse(s: &str) -> Option<Step> {
        Step::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// One stamp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stamp {
    /// Wall time, ns since the Unix epoch.
    pub wall_ns: u128,
    /// The step.
    pub step: Step,
    /// The UAV (0 for the tick).
    pub uav: usize,
    /// Simulated time, where the step has one (else 0).
    pub t: f64,
}

struct Recorder {
    dir: PathBuf,
    stamps: Mutex<Vec<Stamp>>,
}

fn recorder() -> Option<&'static Recorder> {
    static RECORDER: OnceLock<Option<Recorder>> = OnceLock::new();
    RECORDER
        .get_or_init(|| {
            std::env::var_os(ENV).map(|dir| Recorder { dir: dir.into(), stamps: Mutex::new(Vec::new()) })
        })
        .as_ref()
}

/// Stamps `step` now, if stamps are being kept.
pub fn stamp(step: Step, uav: usize, t: f64) {
    if let Some(r) = recorder() {
        let wall_ns = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        if let Ok(mut stamps) = r.stamps.lock() {
            stamps.push(Stamp { wall_ns, step, uav, t });
        }
    }
}

/// Writes this process's stamps so far to `<dir>/<pid>.hops`, appending
/// (as a node leaves; a process that started a second node adds its
/// stamps after the first's). A failure is said on stderr: it loses a
/// measurement, not the episode.
pub fn write_out() {
    let Some(r) = recorder() else { return };
    let stamps = match r.stamps.lock() {
        Ok(mut s) => std::mem::take(&mut *s),
        Err(_) => return,
    };
    let path = r.dir.join(format!("{}.hops", std::process::id()));
    let written = std::fs::OpenOptions::new().create(true).append(true).open(&path).and_then(|f| {
        let mut w = std::io::BufWriter::new(f);
        for s in &stamps {
            writeln!(w, "{} {} {} {:?}", s.wall_ns, s.step.name(), s.uav, s.t)?;
        }
        w.flush()
    });
    if let Err(e) = written {
        eprintln!("{ENV}: writing {}: {e}", path.display());
    }
}

/// The stamps of every `.hops` file in `dir`, in wall-time order; lines
/// that do not parse are skipped.
pub fn read_dir(dir: &Path) -> std::io::Result<Vec<Stamp>> {
    let mut all = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == "hops") {
            for line in std::fs::read_to_string(&path)?.lines() {
                let mut f = line.split(' ');
                let parsed = (|| {
                    Some(Stamp {
                        wall_ns: f.next()?.parse().ok()?,
                        step: Step::parse(f.next()?)?,
                        uav: f.next()?.parse().ok()?,
                        t: f.next()?.parse().ok()?,
                    })
                })();
                all.extend(parsed);
            }
        }
    }
    all.sort_by_key(|s| s.wall_ns);
    Ok(all)
}

/// One decision's steps, as wall-time intervals in microseconds.
#[derive(Clone, Debug, PartialEq)]
pub struct DecisionHops {
    /// The physics' tick of the move's end, to the action server taking
    /// that tick's pose of the UAV.
    pub pose: f64,
    /// That pose, to the result put out (the tick's laws, and what the
    /// server publishes before the result).
    pub server_result: f64,
    /// The result put out, to the controller taking it.
    pub result: f64,
    /// The controller learning and deciding, to its goal request.
    pub decide: f64,
    /// The goal request made, to the action server taking it.
    pub goal: f64,
    /// The goal taken, to the setpoint published.
    pub server_setpoint: f64,
    /// The setpoint published, to the physics taking it.
    pub setpoint: f64,
    /// The physics' tick of the move's end, to the physics taking the
    /// next move's setpoint.
    pub total: f64,
}

/// Each decision that followed a move's result, from the stamps of one
/// episode's processes: each step is matched to the first of the next
/// step for the same UAV after it. Decisions with a step missing (the
/// episode's start, its end) are left out.
pub fn decisions(stamps: &[Stamp]) -> Vec<DecisionHops> {
    let ticks: std::collections::HashMap<u64, u128> =
        stamps.iter().filter(|s| s.step == Step::Tick).map(|s| (tick_key(s.t), s.wall_ns)).collect();
    let first_after = |from: usize, step: Step, uav: usize, t: Option<f64>| {
        stamps[from..]
            .iter()
            .position(|s| s.step == step && s.uav == uav && t.is_none_or(|t| tick_key(s.t) == tick_key(t)))
            .map(|i| from + i)
    };
    let us = |a: u128, b: u128| b.saturating_sub(a) as f64 / 1e3;
    let mut out = Vec::new();
    for (i, s) in stamps.iter().enumerate().filter(|(_, s)| s.step == Step::ResultOut) {
        let (uav, t) = (s.uav, s.t);
        let Some(&tick) = ticks.get(&tick_key(t)) else { continue };
        let pose = stamps[..i]
            .iter()
            .rev()
            .find(|p| p.step == Step::PoseIn && p.uav == uav && tick_key(p.t) == tick_key(t));
        let Some(pose) = pose else { continue };
        let chain = (|| {
            let result_in = first_after(i, Step::ResultIn, uav, Some(t))?;
            let goal_out = first_after(result_in, Step::GoalOut, uav, None)?;
            let goal_in = first_after(goal_out, Step::GoalIn, uav, None)?;
            let setpoint_out = first_after(goal_in, Step::SetpointOut, uav, None)?;
            let setpoint_in = first_after(setpoint_out, Step::SetpointIn, uav, None)?;
            Some([result_in, goal_out, goal_in, setpoint_out, setpoint_in].map(|k| stamps[k].wall_ns))
        })();
        let Some([result_in, goal_out, goal_in, setpoint_out, setpoint_in]) = chain else { continue };
        out.push(DecisionHops {
            pose: us(tick, pose.wall_ns),
            server_result: us(pose.wall_ns, s.wall_ns),
            result: us(s.wall_ns, result_in),
            decide: us(result_in, goal_out),
            goal: us(goal_out, goal_in),
            server_setpoint: us(goal_in, setpoint_out),
            setpoint: us(setpoint_out, setpoint_in),
            total: us(tick, setpoint_in),
        });
    }
    out
}

/// A simulated time as a key that survives its printing (1 us).
fn tick_key(t: f64) -> u64 {
    (t * 1e6).round() as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(us: u128, step: Step, uav: usize, t: f64) -> Stamp {
        Stamp { wall_ns: us * 1000, step, uav, t }
    }

    #[test]
    fn a_decision_is_lined_up_step_by_step_across_the_processes() {
        // UAV 1's move ends at t = 0.04; UAV 0's steps in between do not
        // belong to it.
        let stamps = vec![
            at(0, Step::Tick, 0, 0.02),
            at(1000, Step::Tick, 0, 0.04),
            at(1010, Step::PoseIn, 0, 0.04),
            at(1020, Step::PoseIn, 1, 0.04),
            at(1030, Step::ResultOut, 1, 0.04),
            at(1040, Step::GoalIn, 0, 0.0),
            at(1100, Step::ResultIn, 1, 0.04),
            at(1150, Step::GoalOut, 1, 0.0),
            at(1160, Step::SetpointOut, 0, 0.0),
            at(1200, Step::GoalIn, 1, 0.0),
            at(1210, Step::SetpointOut, 1, 0.0),
            at(1300, Step::SetpointIn, 1, 0.0),
            // The next move of UAV 1 never ends in this episode.
            at(2000, Step::ResultOut, 1, 0.08),
        ];
        let d = decisions(&stamps);
        assert_eq!(
            d,
            vec![DecisionHops {
                pose: 20.0,
                server_result: 10.0,
                result: 70.0,
                decide: 50.0,
                goal: 50.0,
                server_setpoint: 10.0,
                setpoint: 90.0,
                total: 300.0,
            }]
        );
    }

    #[test]
    fn stamps_are_read_back_as_written() {
        let dir = std::env::temp_dir().join(format!("perpetua-hop-trace-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let lines = "5 tick 0 0.02\n7 result_out 1 0.04\nnot a stamp\n";
        std::fs::write(dir.join("1.hops"), lines).unwrap();
        std::fs::write(dir.join("other.txt"), "9 tick 0 0.06\n").unwrap();
        let read = read_dir(&dir);
        std::fs::remove_dir_all(&dir).unwrap();
        let stamp = |wall_ns, step, uav, t| Stamp { wall_ns, step, uav, t };
        assert_eq!(read.unwrap(), vec![stamp(5, Step::Tick, 0, 0.02), stamp(7, Step::ResultOut, 1, 0.04)]);
    }
}
