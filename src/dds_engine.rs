//! `perpetua experiment --engine dds`: the experiment's episodes through
//! the real node processes over DDS, in lockstep, each on a domain of its
//! own, observed from outside by a ROS 2 participant that rebuilds the
//! same metrics as the in-process engine. `jobs` episodes run at a time.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use anyhow::anyhow;
use perpetua_engine::{Config, EpisodeResult, EpisodeSpec};
use perpetua_ros::observer::EpisodeWatcher;
use perpetua_ros::runtime::domain_id_from_env;

use crate::launch::{node_commands, spawn, stop_all, stop_flag, supervise, CheckpointDir, Episode, Pacing};

/// Runs `specs` over DDS, `jobs` (at least 1) at a time; `on_done` is
/// called after each episode. The results are in the order of `specs`.
/// With `respawn`, a node that dies is started again and resumes the
/// episode from its checkpoint.
#[allow(clippy::too_many_arguments)]
pub(crate) fn run(
    config: &Config,
    world_file: String,
    sets: Vec<String>,
    specs: &[EpisodeSpec],
    jobs: usize,
    respawn: bool,
    on_done: &(dyn Fn(&EpisodeResult) + Sync),
) -> anyhow::Result<Vec<EpisodeResult>> {
    let stop = stop_flag()?;
    let base = domain_id_from_env()?;
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<EpisodeResult>>> = Mutex::new(vec![None; specs.len()]);
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let worker = || {
        while failure.lock().unwrap().is_none() {
            let i = next.fetch_add(1, Ordering::SeqCst);
            let Some(spec) = specs.get(i) else { break };
            match run_episode(config, &world_file, &sets, spec, i, base, respawn, stop) {
                Ok(result) => {
                    on_done(&result);
                    results.lock().unwrap()[i] = Some(result);
                }
                Err(e) => {
                    failure.lock().unwrap().get_or_insert(e);
                }
            }
        }
    };
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(worker);
        }
    });
    if let Some(e) = failure.into_inner().unwrap() {
        return Err(e);
    }
    Ok(results.into_inner().unwrap().into_iter().map(|r| r.expect("every episode ran")).collect())
}

/// Episode `i` on a domain of its own.
#[allow(clippy::too_many_arguments)]
fn run_episode(
    config: &Config,
    world_file: &str,
    sets: &[String],
    spec: &EpisodeSpec,
    i: usize,
    base: u16,
    respawn: bool,
    stop: &AtomicBool,
) -> anyhow::Result<EpisodeResult> {
    // A fresh domain per episode: nothing of the last one's transient-local
    // topics is heard again, and episodes running side by side do not meet.
    // Below 102: ROS 2 warns that higher domains' ports may clash on Linux.
    let domain = ((usize::from(base) + i % 50) % 102) as u16;
    let mut watcher = EpisodeWatcher::new(domain, spec.starts.len())?;
    let checkpoints = CheckpointDir::new("dds")?;
    let episode = Episode {
        config,
        world_file: world_file.to_owned(),
        sets: sets.to_vec(),
        algorithm: spec.algorithm,
        starts: &spec.starts,
        pacing: Pacing::Lockstep,
        service_mapping: "enhanced".into(),
        checkpoints: Some(checkpoints.path()),
    };
    let mut nodes = spawn(&node_commands(&episode), Some(domain), true)?;
    let outcome = supervise(&mut nodes, stop, respawn, &mut watcher);
    // The last decisions' telemetry is on its way.
    watcher.drain(Duration::from_millis(300), Duration::from_secs(3))?;
    stop_all(&mut nodes);
    if !outcome.map_err(|e| anyhow!("episode {} ({}): {e}", i, spec.algorithm))? {
        return Err(anyhow!("stopped by Ctrl-C"));
    }
    Ok(watcher.result(config, spec.clone()))
}
