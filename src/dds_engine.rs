//! `perpetua experiment --engine dds`: the experiment's episodes through
//! the real node processes over DDS, one after another in lockstep, each on
//! a domain of its own, observed from outside by a ROS 2 participant that
//! rebuilds the same metrics as the in-process engine.

use std::time::Duration;

use anyhow::anyhow;
use perpetua_engine::{Config, EpisodeResult, EpisodeSpec};
use perpetua_ros::observer::EpisodeWatcher;
use perpetua_ros::runtime::domain_id_from_env;

use crate::launch::{node_commands, spawn, stop_all, stop_flag, supervise, Episode, Pacing};

/// Runs `specs` over DDS; `on_done` is called after each episode.
pub(crate) fn run(
    config: &Config,
    world_file: String,
    sets: Vec<String>,
    specs: &[EpisodeSpec],
    on_done: &dyn Fn(&EpisodeResult),
) -> anyhow::Result<Vec<EpisodeResult>> {
    let stop = stop_flag()?;
    let base = domain_id_from_env()?;
    let mut results = Vec::with_capacity(specs.len());
    for (i, spec) in specs.iter().enumerate() {
        // A fresh domain per episode: nothing of the last one's transient
        // -local topics is heard again.
        let domain = ((usize::from(base) + i % 50) % 233) as u16;
        let mut watcher = EpisodeWatcher::new(domain, spec.starts.len())?;
        let episode = Episode {
            config,
            world_file: world_file.clone(),
            sets: sets.clone(),
            algorithm: spec.algorithm,
            starts: &spec.starts,
            pacing: Pacing::Lockstep,
            service_mapping: "enhanced".into(),
        };
        let mut nodes = spawn(&node_commands(&episode), Some(domain), true)?;
        let outcome = supervise(&mut nodes, &stop, || watcher.poll());
        // The last messages are on their way.
        for _ in 0..20 {
            std::thread::sleep(Duration::from_millis(10));
            watcher.poll();
        }
        stop_all(&mut nodes);
        if !outcome.map_err(|e| anyhow!("episode {} ({}): {e}", i, spec.algorithm))? {
            return Err(anyhow!("stopped by Ctrl-C after {i} episodes"));
        }
        let result = watcher.result(spec.clone(), config.duration_s, config.experiment.sample_period_s);
        on_done(&result);
        results.push(result);
    }
    Ok(results)
}
