//! Runs the first N episodes of the configured experiment on one thread:
//! a fixed workload for profilers (callgrind counts, perf).
//! `cargo run --release -p perpetua-engine --example episodes -- 4 q`
use perpetua_agent::Algorithm;
use perpetua_engine::{episode_specs, run_episodes, Config};

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(4, |s| s.parse().expect("episode count"));
    let algorithms: Vec<Algorithm> = args
        .next()
        .unwrap_or_else(|| "q".into())
        .split(',')
        .map(|a| *Algorithm::ALL.iter().find(|x| x.name() == a).expect("q, q_htn, random or htn_only"))
        .collect();
    let mut config = Config::load(None, &[]).expect("embedded defaults");
    config.experiment.algorithms = algorithms;
    let specs: Vec<_> = episode_specs(&config).into_iter().take(n).collect();
    let start = std::time::Instant::now();
    let results = run_episodes(&config, &specs, 1, &|_| {});
    let pops: u64 = results
        .iter()
        .flat_map(|r| r.samples.last().map(|s| s.uavs.iter().map(|u| u64::from(u.pops)).sum::<u64>()))
        .sum();
    println!("{} episodes in {:.3} s, {} pops", results.len(), start.elapsed().as_secs_f64(), pops);
}
