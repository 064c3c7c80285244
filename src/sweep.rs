//! `perpetua sweep`: the experiment at every point of a grid of
//! configuration values and every seed, in parallel, resumable, shardable
//! across machines, and `perpetua sweep merge` to join the shards.
//!
//! The output directory holds `sweep.json` (the plan: two runs share a
//! directory only when their plans are equal), `units/` (one CSV per point
//! and seed, written atomically, so a killed run loses at most the units it
//! was running and a unit already there is not run again), and, once every
//! unit is there, `sweep.csv` (a row per point, algorithm, seed and
//! episode), `points.csv` and `points.json` (means with 95% intervals, the
//! claims' p-values and effect sizes) and `figures/`.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use perpetua_agent::Algorithm;
use perpetua_engine::sweep::{
    csv_field, points_csv, summarize_points, Shard, SweepAxis, SweepPlan, SweepRow, SweepUnit,
};
use perpetua_engine::{episode_specs, run_episode, Config};
use rayon::prelude::*;

use crate::figures;

/// `perpetua sweep ...` or `perpetua sweep merge ...`.
#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub(crate) struct SweepCommand {
    #[command(subcommand)]
    merge: Option<SweepSubcommand>,
    #[command(flatten)]
    run: SweepArgs,
}

#[derive(Subcommand, Debug)]
enum SweepSubcommand {
    /// Join the output directories of a sweep's shards and write its results.
    Merge(MergeArgs),
}

#[derive(Args, Debug)]
struct SweepArgs {
    /// KEY=V1,V2,... or KEY=START:STOP:STEP sweeps a configuration key over
    /// these values (the grid is every combination of the swept keys);
    /// KEY=VALUE sets it for every point. Repeatable.
    #[arg(long = "set", value_name = "KEY=V1,V2,...", required = true)]
    set: Vec<String>,
    /// Seeds per point: the experiment seed and the ones after it.
    #[arg(long, default_value_t = 1, value_name = "N")]
    seeds: u64,
    /// The first seed (default: the configuration's, 1).
    #[arg(long)]
    seed: Option<u64>,
    /// Algorithms at each point, comma-separated (default: the configuration's, all four).
    #[arg(long, value_delimiter = ',', value_name = "LIST")]
    algorithms: Option<Vec<String>>,
    /// Episode length, simulated seconds (default: the configuration's, 300).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// World and experiment file (TOML) merged over the embedded defaults.
    #[arg(long, value_name = "FILE")]
    world: Option<PathBuf>,
    /// Output directory (resumed when it holds the same sweep).
    #[arg(long, value_name = "DIR", default_value = "results/sweep")]
    out: PathBuf,
    /// Worker threads (0: one per core).
    #[arg(long, value_name = "N", default_value_t = 0)]
    jobs: usize,
    /// Run only shard I of N (1-based) of the sweep's units, e.g. from a
    /// SLURM job array: --shard $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT.
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args, Debug)]
struct MergeArgs {
    /// The shards' output directories.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Where the joined sweep goes (default: the first DIR).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

pub(crate) fn run(command: &SweepCommand) -> anyhow::Result<()> {
    match &command.merge {
        Some(SweepSubcommand::Merge(args)) => merge(args),
        None => sweep(&command.run),
    }
}

const PLAN_FILE: &str = "sweep.json";
const UNITS_DIR: &str = "units";

impl SweepArgs {
    fn plan(&self) -> anyhow::Result<SweepPlan> {
        let mut axes = Vec::new();
        let mut fixed = Vec::new();
        for arg in &self.set {
            let axis = SweepAxis::parse(arg).map_err(|e| anyhow::anyhow!("--set: {e}"))?;
            if axes.iter().any(|a: &SweepAxis| a.key == axis.key) {
                bail!("--set: {} is swept twice; give its values in one --set", axis.key);
            }
            match axis.values.len() {
                1 => fixed.push(arg.clone()),
                _ => axes.push(axis),
            }
        }
        if axes.is_empty() {
            bail!("--set: nothing to sweep; give a key at least two values, e.g. --set world.acceptance_radius=0.9,1.0");
        }
        if let Some(d) = self.duration {
            fixed.push(format!("duration_s={d:?}"));
        }
        let base = Config::load(self.world.as_deref(), &fixed)
            .map_err(|e| anyhow::anyhow!("invalid configuration: {e}"))?;
        let algorithms = match &self.algorithms {
            None => base.experiment.algorithms.clone(),
            Some(names) => names
                .iter()
                .map(|n| Algorithm::from_name(n.trim()))
                .collect::<Result<_, _>>()
                .map_err(|e| anyhow::anyhow!("--algorithms: {e}"))?,
        };
        if self.seeds == 0 {
            bail!("--seeds must be at least 1");
        }
        let first = self.seed.unwrap_or(base.seed);
        let seeds = (0..self.seeds)
            .map(|k| first.checked_add(k).context("--seed + --seeds passes u64::MAX"))
            .collect::<Result<_, _>>()?;
        Ok(SweepPlan {
            axes,
            seeds,
            algorithms,
            fixed,
            world_file: self.world.as_ref().map(|p| p.display().to_string()),
        })
    }
}

fn load(plan: &SweepPlan, sets: &[String]) -> Result<Config, perpetua_engine::ConfigError> {
    Config::load(plan.world_file.as_deref().map(Path::new), sets)
}

/// `dir`'s plan, `None` when it has none.
fn read_plan(dir: &Path) -> anyhow::Result<Option<SweepPlan>> {
    let path = dir.join(PLAN_FILE);
    match fs::read_to_string(&path) {
        Ok(text) => Ok(Some(
            serde_json::from_str(&text).with_context(|| format!("{} is not a sweep plan", path.display()))?,
        )),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// Reads `dir`'s plan, or writes `plan` there when it has none; refuses a
/// directory that holds another sweep.
fn claim_dir(dir: &Path, plan: &SweepPlan) -> anyhow::Result<()> {
    fs::create_dir_all(dir.join(UNITS_DIR)).with_context(|| format!("creating {}", dir.display()))?;
    match read_plan(dir)? {
        Some(theirs) if &theirs != plan => bail!(
            "{} holds another sweep (its {PLAN_FILE} differs from this one's); give another --out, or \
             remove the directory to start again",
            dir.display()
        ),
        Some(_) => Ok(()),
        None => write_atomically(&dir.join(PLAN_FILE), &(serde_json::to_string_pretty(plan)? + "\n")),
    }
}

/// The units whose file is not in `dir` yet.
fn missing_units<'a>(dir: &Path, units: &'a [(SweepUnit, Config)]) -> Vec<&'a SweepUnit> {
    units.iter().map(|(u, _)| u).filter(|u| !dir.join(UNITS_DIR).join(u.file_name()).exists()).collect()
}

fn write_atomically(path: &Path, text: &str) -> anyhow::Result<()> {
    let tmp = path.with_extension("tmp");
    fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

fn unit_csv(plan: &SweepPlan, rows: &[SweepRow]) -> String {
    let mut s = plan.header().join(",");
    s.push('\n');
    for r in rows {
        s.push_str(&r.fields().iter().map(|f| csv_field(f)).collect::<Vec<_>>().join(","));
        s.push('\n');
    }
    s
}

/// A unit's rows from its file, checked against the plan: the header, the
/// point, the seed and the number of episodes.
fn read_unit(
    path: &Path,
    plan: &SweepPlan,
    unit: &SweepUnit,
    episodes: usize,
) -> anyhow::Result<Vec<SweepRow>> {
    let mut reader = csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let header: Vec<String> = reader.headers()?.iter().map(str::to_owned).collect();
    if header != plan.header() {
        bail!("{}: its columns are not this sweep's", path.display());
    }
    let mut rows = Vec::new();
    for (line, record) in reader.records().enumerate() {
        let record = record.with_context(|| format!("{}: row {}", path.display(), line + 1))?;
        let fields: Vec<&str> = record.iter().collect();
        let row = SweepRow::from_fields(plan.axes.len(), &fields)
            .map_err(|e| anyhow::anyhow!("{}: row {}: {e}", path.display(), line + 1))?;
        if row.values != unit.values || row.seed != unit.seed {
            bail!("{}: row {} is of another point or seed", path.display(), line + 1);
        }
        rows.push(row);
    }
    if rows.len() != episodes {
        bail!("{}: {} episodes where the unit has {episodes}", path.display(), rows.len());
    }
    Ok(rows)
}

/// Every unit with its configuration, checked before anything runs.
fn configured_units(plan: &SweepPlan) -> anyhow::Result<Vec<(SweepUnit, Config)>> {
    plan.units()
        .into_iter()
        .map(|u| {
            let c = plan
                .config(&u, |sets| load(plan, sets))
                .map_err(|e| anyhow::anyhow!("invalid configuration: {e}"))?;
            Ok((u, c))
        })
        .collect()
}

fn sweep(args: &SweepArgs) -> anyhow::Result<()> {
    let plan = args.plan()?;
    let shard = match &args.shard {
        Some(s) => Shard::parse(s).map_err(|e| anyhow::anyhow!(e))?,
        None => Shard::ALL,
    };
    let units = configured_units(&plan)?;
    claim_dir(&args.out, &plan)?;
    let units_dir = args.out.join(UNITS_DIR);
    let mut pending = Vec::new();
    let mut done_before = 0;
    for (unit, config) in units.iter().filter(|(u, _)| shard.owns(u)) {
        let path = units_dir.join(unit.file_name());
        let episodes = episode_specs(config).len();
        match path.exists().then(|| read_unit(&path, &plan, unit, episodes)) {
            Some(Ok(_)) => done_before += 1,
            Some(Err(e)) => {
                eprintln!("warning: {e:#}; running the unit again");
                pending.push((unit, config));
            }
            None => pending.push((unit, config)),
        }
    }
    let episodes: usize = pending.iter().map(|(_, c)| episode_specs(c).len()).sum();
    println!(
        "sweep: {} points x {} seed(s) = {} units{}; {} already done, {} to run ({} episodes)",
        plan.points().len(),
        plan.seeds.len(),
        units.len(),
        if shard == Shard::ALL {
            String::new()
        } else {
            format!(" (shard {}/{}: {} of them)", shard.index, shard.count, done_before + pending.len())
        },
        done_before,
        pending.len(),
        episodes
    );
    let bar = crate::episode_bar(episodes, args.quiet);
    let started = Instant::now();
    let threads = if args.jobs == 0 { rayon::current_num_threads() } else { args.jobs };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    pool.install(|| {
        pending.par_iter().try_for_each(|(unit, config)| -> anyhow::Result<()> {
            let specs = episode_specs(config);
            let results: Vec<_> = specs
                .par_iter()
                .map(|spec| {
                    let r = run_episode(config, spec.clone());
                    bar.inc(1);
                    r
                })
                .collect();
            let rows = SweepRow::of_unit(unit, &results);
            write_atomically(&units_dir.join(unit.file_name()), &unit_csv(&plan, &rows))
        })
    })?;
    bar.finish_and_clear();
    println!("ran {} units in {:.1} s on {threads} threads", pending.len(), started.elapsed().as_secs_f64());
    finish(&args.out, &plan, &units)
}

/// Writes the sweep's results when every unit is in `dir`; otherwise says
/// how many are missing.
fn finish(dir: &Path, plan: &SweepPlan, units: &[(SweepUnit, Config)]) -> anyhow::Result<()> {
    let units_dir = dir.join(UNITS_DIR);
    let missing = missing_units(dir, units);
    if !missing.is_empty() {
        println!(
            "{} of {} units are in {}; the results are written once all are (run the other shards, then \
             perpetua sweep merge DIR...)",
            units.len() - missing.len(),
            units.len(),
            dir.display()
        );
        return Ok(());
    }
    let mut rows = Vec::new();
    for (unit, config) in units {
        rows.extend(read_unit(&units_dir.join(unit.file_name()), plan, unit, episode_specs(config).len())?);
    }
    write_atomically(&dir.join("sweep.csv"), &unit_csv(plan, &rows))?;
    let mut points = summarize_points(plan, &rows);
    // Each point's limit (the seed does not change it).
    for (point, (_, config)) in points.iter_mut().zip(units.iter().step_by(plan.seeds.len())) {
        point.limit_pops_per_s = perpetua_engine::limit::limit(config).ok().map(|l| l.pops_per_s);
    }
    write_atomically(&dir.join("points.csv"), &points_csv(plan, &points))?;
    write_atomically(&dir.join("points.json"), &(serde_json::to_string_pretty(&points)? + "\n"))?;
    let figures_dir = dir.join("figures");
    fs::create_dir_all(&figures_dir)?;
    let drawn = figures::sweep(&figures_dir, plan, &points)?;
    print!("{}", claims_table(plan, &points));
    print!("{}", shares_table(plan, &points));
    println!(
        "results written to {}/ (sweep.csv, points.csv, points.json{})",
        dir.display(),
        if drawn.is_empty() { String::new() } else { format!(", figures/: {}", drawn.join(", ")) }
    );
    Ok(())
}

fn fmt_p(p: f64) -> String {
    if p < 1e-3 {
        format!("{p:.0e}")
    } else {
        format!("{p:.3}")
    }
}

/// The claims at each point, as a Markdown table: pooled over the seeds,
/// and in how many seeds each holds alone.
fn claims_table(plan: &SweepPlan, points: &[perpetua_engine::sweep::PointSummary]) -> String {
    let keys: Vec<&str> = plan.axes.iter().map(|a| a.key.as_str()).collect();
    let mut s = format!("| {} | collects more | fewer states | varies less |\n", keys.join(" | "));
    s.push_str(&format!("|{}---|---|---|\n", "---|".repeat(keys.len())));
    for p in points {
        let cells: Vec<String> = p
            .claims
            .iter()
            .map(|c| {
                let verdict = if c.claim.holds { "holds" } else { "no" };
                let effect = if c.claim.test == "brown_forsythe" { "sd ratio" } else { "d" };
                format!(
                    "{verdict} (p {}, {effect} {:.2}; {}/{} seeds)",
                    fmt_p(c.claim.p),
                    c.effect,
                    c.seeds_holding,
                    p.seeds
                )
            })
            .collect();
        let cells = if cells.is_empty() { vec!["n/a (needs q and q_htn)".to_owned(); 3] } else { cells };
        s.push_str(&format!("| {} | {} |\n", p.values.join(" | "), cells.join(" | ")));
    }
    s
}

/// Each algorithm's pop rate in the last 60 s as a share of the point's
/// limit, as a Markdown table.
fn shares_table(plan: &SweepPlan, points: &[perpetua_engine::sweep::PointSummary]) -> String {
    let keys: Vec<&str> = plan.axes.iter().map(|a| a.key.as_str()).collect();
    let names: Vec<&str> = plan.algorithms.iter().map(|a| a.name()).collect();
    let mut s = format!("\n| {} | limit, pops/s | {} |\n", keys.join(" | "), names.join(" | "));
    s.push_str(&format!("|{}---|{}\n", "---|".repeat(keys.len()), "---|".repeat(names.len())));
    for p in points {
        let cells: Vec<String> = p
            .algorithms
            .iter()
            .map(|a| match p.limit_pops_per_s {
                Some(l) if l > 0.0 => {
                    format!("{:.3} ({:.0}%)", a.final_pop_rate.mean, 100.0 * a.final_pop_rate.mean / l)
                }
                _ => format!("{:.3}", a.final_pop_rate.mean),
            })
            .collect();
        let limit = p.limit_pops_per_s.map_or("n/a".to_owned(), |l| format!("{l:.3}"));
        s.push_str(&format!("| {} | {limit} | {} |\n", p.values.join(" | "), cells.join(" | ")));
    }
    s
}

fn merge(args: &MergeArgs) -> anyhow::Result<()> {
    let shard_plan = |dir: &Path| -> anyhow::Result<SweepPlan> {
        read_plan(dir)?.with_context(|| {
            format!("reading {} (is {} a sweep's output?)", dir.join(PLAN_FILE).display(), dir.display())
        })
    };
    let plan = shard_plan(&args.dirs[0])?;
    for dir in &args.dirs[1..] {
        if shard_plan(dir)? != plan {
            bail!("{} and {} hold different sweeps", args.dirs[0].display(), dir.display());
        }
    }
    let out = args.out.clone().unwrap_or_else(|| args.dirs[0].clone());
    claim_dir(&out, &plan)?;
    let units = configured_units(&plan)?;
    let mut copied = 0;
    for (unit, config) in &units {
        let target = out.join(UNITS_DIR).join(unit.file_name());
        let episodes = episode_specs(config).len();
        if target.exists() {
            read_unit(&target, &plan, unit, episodes)?;
            continue;
        }
        if let Some(source) =
            args.dirs.iter().map(|d| d.join(UNITS_DIR).join(unit.file_name())).find(|p| p.exists())
        {
            read_unit(&source, &plan, unit, episodes)?;
            let text =
                fs::read_to_string(&source).with_context(|| format!("reading {}", source.display()))?;
            write_atomically(&target, &text)?;
            copied += 1;
        }
    }
    println!("merged {} directories into {} ({copied} units copied)", args.dirs.len(), out.display());
    let missing: Vec<String> = missing_units(&out, &units).into_iter().map(SweepUnit::file_name).collect();
    if !missing.is_empty() {
        bail!(
            "{} of {} units are missing (e.g. {}); run the shards that hold them, then merge again",
            missing.len(),
            units.len(),
            missing.iter().take(3).cloned().collect::<Vec<_>>().join(", ")
        );
    }
    finish(&out, &plan, &units)
}
