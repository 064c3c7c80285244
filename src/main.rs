//! `perpetua`: the thesis's experiment (the default), and the benchmarks.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use perpetua_agent::Algorithm;
use perpetua_engine::{episode_specs, run_episodes, summarize, Config};

mod bags;
mod bench;
mod dds_engine;
mod figures;
mod launch;
mod limit;
mod report;
mod sweep;

#[derive(Parser, Debug)]
#[command(
    name = "perpetua",
    version,
    about = "Perpetual sparse rewards: two UAVs learn with Q-learning or Q-learning guided by an HTN planner",
    long_about = "perpetua reproduces the thesis \"Combining Learning With Knowledge-rich Planning Allows For \
Efficient Multi-agent Solutions To The Problem Of Perpetual Sparse Rewards\". With no subcommand it runs \
the thesis's experiment (chapter 4) with the embedded defaults and writes its results to results/.",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    experiment: ExperimentArgs,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the thesis's experiment: every algorithm over every start pair (the default).
    Experiment(ExperimentArgs),
    /// Run the experiment at every point of a grid of configuration values and every seed
    /// (resumable; --shard splits it across machines; `sweep merge` joins the shards).
    Sweep(sweep::SweepCommand),
    /// The most pops any policy could collect in the configured world (an upper bound), and what it assumes.
    Limit(limit::LimitArgs),
    /// Measure the experiment's wall time, the HTN planner and the proximity index.
    Bench(bench::BenchArgs),
    /// Run one episode as the four ROS 2 nodes over DDS (physics, action_server, two uav_controllers).
    Launch(launch::LaunchArgs),
    /// Inspect or repair a bag.
    #[command(subcommand)]
    Bag(bags::BagCommand),
    /// Record the graph's topics over DDS into a rosbag2 MCAP bag until SIGINT or SIGTERM.
    Record(bags::RecordArgs),
    /// Publish a bag's messages onto DDS with their original timing.
    Replay(bags::ReplayArgs),
    /// Run one node program: physics, action_server or uav_controller, with --ros-args.
    Node {
        /// physics, action_server or uav_controller.
        name: String,
        /// The node's arguments: --ros-args -p name:=value -r from:=to --params-file FILE ...
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

/// The configuration every command shares.
#[derive(Args, Debug, Clone, Default)]
pub(crate) struct ConfigArgs {
    /// World and experiment file (TOML) merged over the embedded defaults
    /// (launch_scripts/worlds/thesis.toml).
    #[arg(long, value_name = "FILE")]
    world: Option<PathBuf>,
    /// Override one configuration key, e.g. --set world.acceptance_radius=0.9 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

impl ConfigArgs {
    pub(crate) fn load(&self, extra: &[String]) -> anyhow::Result<Config> {
        let mut sets = self.set.clone();
        sets.extend_from_slice(extra);
        Config::load(self.world.as_deref(), &sets).map_err(|e| anyhow::anyhow!("invalid configuration: {e}"))
    }
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, Default, PartialEq, Eq)]
enum EngineKind {
    #[default]
    Inproc,
    Dds,
}

#[derive(Args, Debug, Clone, Default)]
struct ExperimentArgs {
    /// Experiment seed (default: the configuration's, 1).
    #[arg(long)]
    seed: Option<u64>,
    /// Episode length, simulated seconds (default: the configuration's, 300).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Algorithms to run, comma-separated: q, q_htn, random, htn_only (default: all four).
    #[arg(long, value_delimiter = ',', value_name = "LIST")]
    algorithms: Option<Vec<String>>,
    /// Directory for summary.json, summary.md, episodes.csv, timeseries.csv and figures/.
    #[arg(long, value_name = "DIR", default_value = "results")]
    out: PathBuf,
    /// Worker threads (0: one per core); with --engine dds, episodes run side by side.
    #[arg(long, value_name = "N", default_value_t = 0)]
    jobs: usize,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// inproc: the node logic in this process (fast, bit-for-bit reproducible);
    /// dds: the real node processes over DDS, in lockstep, a domain per episode.
    #[arg(long, value_enum, default_value_t = EngineKind::Inproc)]
    engine: EngineKind,
    /// Record every episode as a rosbag2 MCAP bag under DIR (<algorithm>_<episode>); in-process engine only.
    #[arg(long, value_name = "DIR")]
    bags: Option<PathBuf>,
    /// With --engine dds: start a node that dies again, as ROS 2 launch's respawn does; it resumes its episode from its checkpoint.
    #[arg(long)]
    respawn: bool,
    #[command(flatten)]
    config: ConfigArgs,
}

impl ExperimentArgs {
    fn config(&self) -> anyhow::Result<Config> {
        self.config.load(&self.extra_sets()?)
    }

    /// The flags as configuration overrides.
    fn extra_sets(&self) -> anyhow::Result<Vec<String>> {
        let mut extra = Vec::new();
        if let Some(seed) = self.seed {
            extra.push(format!("seed={seed}"));
        }
        if let Some(d) = self.duration {
            extra.push(format!("duration_s={d:?}"));
        }
        if let Some(list) = &self.algorithms {
            for name in list {
                Algorithm::from_name(name.trim()).map_err(|e| anyhow::anyhow!("--algorithms: {e}"))?;
            }
            let quoted: Vec<String> = list.iter().map(|a| format!("\"{}\"", a.trim())).collect();
            extra.push(format!("experiment.algorithms=[{}]", quoted.join(", ")));
        }
        Ok(extra)
    }
}

/// The progress bar of a run of `episodes` episodes (hidden with `--quiet`).
pub(crate) fn episode_bar(episodes: usize, quiet: bool) -> ProgressBar {
    let bar = if quiet { ProgressBar::hidden() } else { ProgressBar::new(episodes as u64) };
    bar.set_style(
        ProgressStyle::with_template("{spinner} episodes {pos}/{len} [{bar:40}] {elapsed_precise} eta {eta}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar
}

fn run_experiment(args: &ExperimentArgs) -> anyhow::Result<()> {
    let config = args.config()?;
    let specs = episode_specs(&config);
    let bar = episode_bar(specs.len(), args.quiet);
    let started = Instant::now();
    let episodes = match args.engine {
        EngineKind::Inproc if args.respawn => {
            anyhow::bail!(
                "--respawn starts the node processes of --engine dds again; the in-process engine has none"
            )
        }
        EngineKind::Inproc => match &args.bags {
            None => run_episodes(&config, &specs, args.jobs, &|_| bar.inc(1)),
            Some(dir) => bags::run_with_bags(&config, &specs, args.jobs, dir, &|_| bar.inc(1))?,
        },
        EngineKind::Dds if args.bags.is_some() => {
            anyhow::bail!("--bags records the in-process engine's episodes; with --engine dds, run perpetua record beside it")
        }
        EngineKind::Dds => {
            let sets = [args.config.set.clone(), args.extra_sets()?].concat();
            let jobs = if args.jobs == 0 { rayon::current_num_threads() } else { args.jobs };
            dds_engine::run(
                &config,
                launch::world_file_arg(&args.config)?,
                sets,
                &specs,
                jobs,
                args.respawn,
                &|_| bar.inc(1),
            )?
        }
    };
    let wall_s = started.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let summary = summarize(&config, &episodes);
    let bound = perpetua_engine::limit::limit(&config);
    let threads = match (args.engine, args.jobs) {
        (_, 0) => rayon::current_num_threads(),
        (_, j) => j,
    };
    let run = report::RunInfo { wall_s, threads };
    print!("{}", report::table(&config, &summary, &run, &bound));
    report::write_all(&args.out, &config, &summary, &episodes, &run, &bound)
        .with_context(|| format!("writing the results to {}", args.out.display()))?;
    println!(
        "results written to {}/ (summary.json, summary.md, episodes.csv, timeseries.csv, figures/)",
        args.out.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    // Output piped into `head` ends quietly, as other command-line tools do,
    // not with a panic on the broken pipe.
    // SAFETY: called before any thread starts; SIG_DFL is a valid handler.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result = match &cli.command {
        None => run_experiment(&cli.experiment),
        Some(Command::Experiment(args)) => run_experiment(args),
        Some(Command::Sweep(command)) => sweep::run(command),
        Some(Command::Limit(args)) => limit::run(args),
        Some(Command::Bench(args)) => bench::run(args),
        Some(Command::Launch(args)) => launch::run(args),
        Some(Command::Bag(command)) => bags::run(command),
        Some(Command::Record(args)) => bags::record(args),
        Some(Command::Replay(args)) => bags::replay(args),
        Some(Command::Node { name, args }) => return perpetua::node_main(name, args.clone()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
