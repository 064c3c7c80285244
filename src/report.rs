//! The experiment's outputs: the table on stdout, summary.json,
//! summary.md, episodes.csv, timeseries.csv and the figures.

use std::fmt::Write as _;
use std::fs;
use std::path::Path;

use perpetua_agent::Algorithm;
use perpetua_engine::episode::numbered;
use perpetua_engine::experiment::{AlgorithmSummary, Comparison, ExperimentSummary, THESIS_FIGURES};
use perpetua_engine::limit::{Limit, LimitError};
use perpetua_engine::stats::Summary;
use perpetua_engine::{Config, EpisodeResult};
use serde_json::{json, Map, Value};

use crate::figures;

/// How the run went, beside what it computed.
pub(crate) struct RunInfo {
    pub(crate) wall_s: f64,
    pub(crate) threads: usize,
}

fn stat_json(s: &Summary) -> Value {
    json!({ "mean": s.mean, "sd": s.sd, "min": s.min, "max": s.max })
}

fn algorithm_json(a: &AlgorithmSummary) -> Value {
    let mut m = Map::new();
    m.insert("episodes".into(), json!(a.episodes));
    m.insert("cumulative_reward_sum".into(), stat_json(&a.cumulative_reward_sum));
    m.insert("pops_sum".into(), stat_json(&a.pops_sum));
    for (u, s) in a.states_visited.iter().enumerate() {
        m.insert(format!("states_visited_uav_{u}"), stat_json(s));
    }
    m.insert("states_visited_mean".into(), stat_json(&a.states_visited_mean));
    m.insert("collisions".into(), stat_json(&a.collisions));
    m.insert("final_pop_rate".into(), stat_json(&a.final_pop_rate));
    m.insert("off_target_pop_share".into(), json!(a.off_target_pop_share));
    m.insert("failed_moves".into(), json!(a.failed_moves));
    m.insert("source_shares".into(), json!(a.source_shares));
    Value::Object(m)
}

/// summary.json (docs/metrics.md).
pub(crate) fn summary_json(
    config: &Config,
    summary: &ExperimentSummary,
    run: &RunInfo,
    limit: &Result<Limit, LimitError>,
) -> Value {
    let algorithms: Map<String, Value> =
        summary.algorithms.iter().map(|a| (a.algorithm.name().to_owned(), algorithm_json(a))).collect();
    json!({
        "seed": config.seed,
        "duration_s": config.duration_s,
        "world": config.world,
        "wall_s": run.wall_s,
        "threads": run.threads,
        "config": config,
        "algorithms": algorithms,
        "comparisons": summary.comparisons,
        "claims": summary.claims,
        "thesis": THESIS_FIGURES,
        "limit": match limit {
            Ok(l) => serde_json::to_value(l).unwrap_or(Value::Null),
            Err(e) => json!({ "error": e.to_string() }),
        },
    })
}

fn fmt_stat(s: &Summary) -> String {
    format!("{:.2} [{:.2}, {:.2}] sd {:.2}", s.mean, s.min, s.max, s.sd)
}

fn fmt_p(p: f64) -> String {
    if p.is_nan() {
        "n/a".into()
    } else if p < 1e-4 {
        format!("{p:.1e}")
    } else {
        format!("{p:.4}")
    }
}

fn thesis_cell(a: Algorithm) -> String {
    match THESIS_FIGURES.iter().find(|t| t.algorithm == a) {
        Some(t) => format!(
            "reward ~{} [{}, {}]; states {} / {}",
            t.cumulative_reward_sum_mean,
            t.cumulative_reward_sum_range.0,
            t.cumulative_reward_sum_range.1,
            t.states_visited_mean.0,
            t.states_visited_mean.1
        ),
        None => "-".into(),
    }
}

fn comparison_rows(comparisons: &[Comparison]) -> String {
    let mut s = String::from(
        "| a vs b | metric | mean a | mean b | sd a | sd b | Welch p | Mann-Whitney p | Brown-Forsythe p |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for c in comparisons {
        let _ = writeln!(
            s,
            "| {} vs {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {} | {} | {} |",
            c.a,
            c.b,
            c.metric,
            c.mean_a,
            c.mean_b,
            c.sd_a,
            c.sd_b,
            fmt_p(c.welch_p),
            fmt_p(c.mann_whitney_p),
            fmt_p(c.brown_forsythe_p)
        );
    }
    s
}

/// The table of results beside the thesis's figures, the tests and the
/// verdict on each claim, as Markdown (also what is printed).
pub(crate) fn table(
    config: &Config,
    summary: &ExperimentSummary,
    run: &RunInfo,
    limit: &Result<Limit, LimitError>,
) -> String {
    let episodes: usize = summary.algorithms.iter().map(|a| a.episodes).sum();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "perpetua experiment: seed {}, {} s episodes, r = {} m, {} episodes in {:.2} s on {} thread(s)\n",
        config.seed, config.duration_s, config.world.acceptance_radius, episodes, run.wall_s, run.threads
    );
    let uavs = config.experiment.uavs;
    let states_header: Vec<String> = (0..uavs).map(|u| format!("UAV_{u}")).collect();
    let _ = writeln!(
        s,
        "| algorithm | episodes | cumulative reward, sum of UAVs: mean [min, max] sd | pops, sum: mean [min, max] sd | \
         states visited ({}) | collisions | off-target pops | pops/s, last 60 s (share of the limit) | thesis |",
        states_header.join(" / ")
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|\n");
    for a in &summary.algorithms {
        let states: Vec<String> = a.states_visited.iter().map(|v| format!("{:.1}", v.mean)).collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.2} | {:.1}% | {} | {} |",
            a.algorithm,
            a.episodes,
            fmt_stat(&a.cumulative_reward_sum),
            fmt_stat(&a.pops_sum),
            states.join(" / "),
            a.collisions.mean,
            100.0 * a.off_target_pop_share,
            crate::limit::share(a.final_pop_rate.mean, limit),
            thesis_cell(a.algorithm)
        );
    }
    match limit {
        Ok(l) => {
            let _ = writeln!(
                s,
                "\nThe limit: {:.3} pops/s, the most any policy collects here in the hop model (perpetua limit says what it assumes).",
                l.pops_per_s
            );
        }
        Err(e) => {
            let _ = writeln!(s, "\nNo limit for this world: {e}");
        }
    }
    if !summary.comparisons.is_empty() {
        s.push_str("\nTwo-sided tests, alpha = 0.05:\n\n");
        s.push_str(&comparison_rows(&summary.comparisons));
    }
    if !summary.claims.is_empty() {
        s.push_str("\nThe thesis's claims (q_htn against q):\n\n");
        for c in &summary.claims {
            let verdict = if c.holds {
                "holds".to_owned()
            } else if c.direction_as_thesis {
                "does not hold: the difference points the thesis's way but is not significant".to_owned()
            } else {
                "does not hold: the difference points the other way".to_owned()
            };
            let _ = writeln!(s, "- {}: {} ({} p = {} on {})", c.claim, verdict, c.test, fmt_p(c.p), c.metric);
        }
    }
    s
}

fn episodes_csv(episodes: &[EpisodeResult]) -> String {
    let uavs = episodes.first().map_or(0, |e| e.last().uavs.len());
    let mut s = String::from(
        "algorithm,episode,starts,cumulative_reward_sum,pops_sum,states_visited_mean,collisions,off_target_pops,failed_moves",
    );
    for u in 0..uavs {
        for col in [
            "cumulative_reward",
            "pops",
            "states_visited",
            "decisions",
            "random",
            "optimal",
            "planner",
            "no_plan",
        ] {
            let _ = write!(s, ",{col}_uav_{u}");
        }
    }
    s.push('\n');
    for (i, e) in numbered(episodes) {
        let last = e.last();
        let _ = write!(
            s,
            "{},{},{},{},{},{},{},{},{}",
            e.spec.algorithm,
            i,
            e.spec.starts_text(),
            e.cumulative_reward_sum(),
            e.pops_sum(),
            e.states_visited_mean(),
            last.collisions,
            e.off_target_pops,
            e.failed_moves
        );
        for u in &last.uavs {
            let _ = write!(
                s,
                ",{},{},{},{},{},{},{},{}",
                u.cumulative_reward,
                u.pops,
                u.states_visited,
                u.decisions,
                u.sources.random,
                u.sources.optimal,
                u.sources.planner,
                u.sources.no_plan
            );
        }
        s.push('\n');
    }
    s
}

fn timeseries_csv(episodes: &[EpisodeResult]) -> String {
    let mut s =
        String::from("algorithm,episode,t,uav,cumulative_reward,pops,states_visited,eps,collisions\n");
    for (i, e) in numbered(episodes) {
        for sample in &e.samples {
            for (u, m) in sample.uavs.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "{},{},{},{},{},{},{},{},{}",
                    e.spec.algorithm,
                    i,
                    sample.t,
                    u,
                    m.cumulative_reward,
                    m.pops,
                    m.states_visited,
                    m.eps,
                    sample.collisions
                );
            }
        }
    }
    s
}

/// Writes every output file into `out`.
pub(crate) fn write_all(
    out: &Path,
    config: &Config,
    summary: &ExperimentSummary,
    episodes: &[EpisodeResult],
    run: &RunInfo,
    limit: &Result<Limit, LimitError>,
) -> anyhow::Result<()> {
    fs::create_dir_all(out.join("figures"))?;
    let json = serde_json::to_string_pretty(&summary_json(config, summary, run, limit))?;
    fs::write(out.join("summary.json"), json + "\n")?;
    let md = format!("# perpetua experiment\n\n{}", table(config, summary, run, limit));
    fs::write(out.join("summary.md"), md)?;
    fs::write(out.join("episodes.csv"), episodes_csv(episodes))?;
    fs::write(out.join("timeseries.csv"), timeseries_csv(episodes))?;
    figures::write_all(&out.join("figures"), config, episodes)?;
    Ok(())
}
