//! The thesis's experiment (chapter 4, docs/experiment.md): every algorithm
//! over every start set, episodes in parallel, then the summary table and
//! the tests of the three claims.

use perpetua_agent::Algorithm;
use rayon::prelude::*;
use serde::Serialize;

use crate::config::Config;
use crate::episode::{EpisodeResult, EpisodeSpec};
use crate::stats::{Summary, TwoSamples};

/// The episodes of the experiment, in output order: by algorithm as
/// configured, then by start set.
pub fn episode_specs(config: &Config) -> Vec<EpisodeSpec> {
    let sets = config.start_sets();
    config
        .experiment
        .algorithms
        .iter()
        .flat_map(|&algorithm| {
            sets.iter().map(move |starts| EpisodeSpec { algorithm, starts: starts.clone() })
        })
        .collect()
}

/// Runs `specs` on `threads` threads (0: all cores); `on_done` is called
/// as each episode finishes (for a progress bar). Results come back in the
/// order of `specs` whatever the threads do.
pub fn run_episodes(
    config: &Config,
    specs: &[EpisodeSpec],
    threads: usize,
    on_done: &(dyn Fn(&EpisodeResult) + Sync),
) -> Vec<EpisodeResult> {
    run_episodes_observed(config, specs, threads, &|_, _| crate::episode::NoObserver, &|_| {}, on_done)
}

/// As [`run_episodes`], with an observer per episode (a bag recorder):
/// `make(i, spec)` makes episode i's observer, `finish` takes it back
/// when the episode is over.
pub fn run_episodes_observed<O: crate::episode::EpisodeObserver>(
    config: &Config,
    specs: &[EpisodeSpec],
    threads: usize,
    make: &(dyn Fn(usize, &EpisodeSpec) -> O + Sync),
    finish: &(dyn Fn(O) + Sync),
    on_done: &(dyn Fn(&EpisodeResult) + Sync),
) -> Vec<EpisodeResult> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool");
    pool.install(|| {
        specs
            .par_iter()
            .enumerate()
            .map(|(i, spec)| {
                let mut observer = make(i, spec);
                let r = crate::episode::Engine::new(config, spec.clone()).run(&mut observer);
                finish(observer);
                on_done(&r);
                r
            })
            .collect()
    })
}

/// One algorithm's results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlgorithmSummary {
    /// The algorithm.
    pub algorithm: Algorithm,
    /// Episodes run.
    pub episodes: usize,
    /// Sum over the UAVs of the cumulative reward.
    pub cumulative_reward_sum: Summary,
    /// Sum over the UAVs of the pops.
    pub pops_sum: Summary,
    /// States visited, by UAV.
    pub states_visited: Vec<Summary>,
    /// States visited, mean of the UAVs.
    pub states_visited_mean: Summary,
    /// Collision events per episode.
    pub collisions: Summary,
    /// Summed pops per second in the last 60 s of each episode.
    pub final_pop_rate: Summary,
    /// Share of pops made from another way-point than the bubble's.
    pub off_target_pop_share: f64,
    /// Moves that timed out, all episodes.
    pub failed_moves: u64,
    /// Shares of all decisions: random, optimal, planner; and the share of
    /// planner requests that found no plan.
    pub source_shares: SourceShares,
}

/// Where the actions came from, as shares.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SourceShares {
    /// Random actions / decisions.
    pub random: f64,
    /// Optimal actions / decisions.
    pub optimal: f64,
    /// Planner actions / decisions.
    pub planner: f64,
    /// No-plan answers / planner requests.
    pub no_plan: f64,
}

/// The metrics the comparisons test.
pub const COMPARED_METRICS: [&str; 3] = ["cumulative_reward_sum", "pops_sum", "states_visited_mean"];

fn metric(r: &EpisodeResult, name: &str) -> f64 {
    match name {
        "cumulative_reward_sum" => r.cumulative_reward_sum(),
        "pops_sum" => f64::from(r.pops_sum()),
        "states_visited_mean" => r.states_visited_mean(),
        other => unreachable!("unknown metric {other}"),
    }
}

/// A two-sample comparison of one metric.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// The first algorithm.
    pub a: Algorithm,
    /// The second algorithm.
    pub b: Algorithm,
    /// The metric.
    pub metric: &'static str,
    /// Means and standard deviations of a and b.
    pub mean_a: f64,
    /// Mean of b.
    pub mean_b: f64,
    /// Sample sd of a.
    pub sd_a: f64,
    /// Sample sd of b.
    pub sd_b: f64,
    /// Welch's t, two-sided.
    pub welch_p: f64,
    /// Mann-Whitney U, two-sided.
    pub mann_whitney_p: f64,
    /// Brown-Forsythe, equal variances.
    pub brown_forsythe_p: f64,
}

/// Whether one of the thesis's claims holds here.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Claim {
    /// The claim, in the thesis's words.
    pub claim: &'static str,
    /// The comparison it rests on (q_htn against q).
    pub metric: &'static str,
    /// The test whose p decides.
    pub test: &'static str,
    /// That p-value.
    pub p: f64,
    /// Whether the difference points the thesis's way.
    pub direction_as_thesis: bool,
    /// Direction as the thesis and p < 0.05.
    pub holds: bool,
}

/// Significance level of every test (two-sided).
pub const ALPHA: f64 = 0.05;

/// The experiment's summary: per algorithm, comparisons and claims.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExperimentSummary {
    /// Per algorithm, in configured order.
    pub algorithms: Vec<AlgorithmSummary>,
    /// q_htn against q and each baseline; q against random.
    pub comparisons: Vec<Comparison>,
    /// The thesis's three claims (q_htn against q), when both ran.
    pub claims: Vec<Claim>,
}

fn of_algorithm(episodes: &[EpisodeResult], a: Algorithm) -> Vec<&EpisodeResult> {
    episodes.iter().filter(|r| r.spec.algorithm == a).collect()
}

fn summarize_algorithm(a: Algorithm, runs: &[&EpisodeResult]) -> AlgorithmSummary {
    let values =
        |f: &dyn Fn(&EpisodeResult) -> f64| Summary::of(&runs.iter().map(|r| f(r)).collect::<Vec<_>>());
    let uavs = runs.first().map_or(0, |r| r.last().uavs.len());
    let pops: u64 = runs.iter().map(|r| u64::from(r.pops_sum())).sum();
    let off: u64 = runs.iter().map(|r| r.off_target_pops).sum();
    let (mut random, mut optimal, mut planner, mut no_plan) = (0u64, 0u64, 0u64, 0u64);
    for u in runs.iter().flat_map(|r| &r.last().uavs) {
        random += u.sources.random;
        optimal += u.sources.optimal;
        planner += u.sources.planner;
        no_plan += u.sources.no_plan;
    }
    let decisions = (random + optimal + planner).max(1) as f64;
    AlgorithmSummary {
        algorithm: a,
        episodes: runs.len(),
        cumulative_reward_sum: values(&|r| r.cumulative_reward_sum()),
        pops_sum: values(&|r| f64::from(r.pops_sum())),
        states_visited: (0..uavs).map(|u| values(&|r| r.last().uavs[u].states_visited as f64)).collect(),
        states_visited_mean: values(&|r| r.states_visited_mean()),
        collisions: values(&|r| r.last().collisions as f64),
        final_pop_rate: values(&|r| r.pop_rate_in_last(crate::metrics::FINAL_WINDOW_S)),
        off_target_pop_share: off as f64 / pops.max(1) as f64,
        failed_moves: runs.iter().map(|r| r.failed_moves).sum(),
        source_shares: SourceShares {
            random: random as f64 / decisions,
            optimal: optimal as f64 / decisions,
            planner: planner as f64 / decisions,
            no_plan: no_plan as f64 / (planner + no_plan).max(1) as f64,
        },
    }
}

/// Compares algorithms `a` and `b` on `metric`.
pub fn compare(
    episodes: &[EpisodeResult],
    a: Algorithm,
    b: Algorithm,
    metric_name: &'static str,
) -> Comparison {
    let xs: Vec<f64> = of_algorithm(episodes, a).into_iter().map(|r| metric(r, metric_name)).collect();
    let ys: Vec<f64> = of_algorithm(episodes, b).into_iter().map(|r| metric(r, metric_name)).collect();
    compare_values(a, b, metric_name, &xs, &ys)
}

/// Compares `a`'s values `xs` of `metric` with `b`'s values `ys`.
pub fn compare_values(
    a: Algorithm,
    b: Algorithm,
    metric: &'static str,
    xs: &[f64],
    ys: &[f64],
) -> Comparison {
    let t = TwoSamples::of(xs, ys);
    Comparison {
        a,
        b,
        metric,
        mean_a: t.a.mean,
        mean_b: t.b.mean,
        sd_a: t.a.sd,
        sd_b: t.b.sd,
        welch_p: t.welch_p,
        mann_whitney_p: t.mann_whitney_p,
        brown_forsythe_p: t.brown_forsythe_p,
    }
}

/// The thesis's three claims from the comparisons of q_htn against q on
/// the summed cumulative reward and on the states visited.
pub fn claims_of(reward: &Comparison, states: &Comparison) -> Vec<Claim> {
    let claim = |claim, c: &Comparison, test, p: f64, direction_as_thesis: bool| Claim {
        claim,
        metric: c.metric,
        test,
        p,
        direction_as_thesis,
        holds: direction_as_thesis && p < ALPHA,
    };
    vec![
        claim("planning collects more", reward, "welch", reward.welch_p, reward.mean_a > reward.mean_b),
        claim(
            "planning explores fewer states",
            states,
            "welch",
            states.welch_p,
            states.mean_a < states.mean_b,
        ),
        claim(
            "planning varies less with the starting points",
            reward,
            "brown_forsythe",
            reward.brown_forsythe_p,
            reward.sd_a < reward.sd_b,
        ),
    ]
}

/// Summarizes an experiment's episodes.
pub fn summarize(config: &Config, episodes: &[EpisodeResult]) -> ExperimentSummary {
    let ran = &config.experiment.algorithms;
    let algorithms =
        ran.iter().map(|&a| summarize_algorithm(a, &of_algorithm(episodes, a))).collect::<Vec<_>>();
    let mut pairs = Vec::new();
    if ran.contains(&Algorithm::QHtn) {
        for b in [Algorithm::Q, Algorithm::Random, Algorithm::HtnOnly] {
            if ran.contains(&b) {
                pairs.push((Algorithm::QHtn, b));
            }
        }
    }
    if ran.contains(&Algorithm::Q) && ran.contains(&Algorithm::Random) {
        pairs.push((Algorithm::Q, Algorithm::Random));
    }
    let comparisons: Vec<Comparison> = pairs
        .iter()
        .flat_map(|&(a, b)| COMPARED_METRICS.iter().map(move |&m| compare(episodes, a, b, m)))
        .collect();
    let find =
        |m: &str| comparisons.iter().find(|c| c.a == Algorithm::QHtn && c.b == Algorithm::Q && c.metric == m);
    let claims = match (find("cumulative_reward_sum"), find("states_visited_mean")) {
        (Some(reward), Some(states)) => claims_of(reward, states),
        _ => Vec::new(),
    };
    ExperimentSummary { algorithms, comparisons, claims }
}

/// The thesis's published figures (chapter 4), for the table beside ours.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ThesisFigures {
    /// The algorithm.
    pub algorithm: Algorithm,
    /// Mean of the summed cumulative reward.
    pub cumulative_reward_sum_mean: f64,
    /// Its range.
    pub cumulative_reward_sum_range: (f64, f64),
    /// Mean states visited by UAV_0 and UAV_1.
    pub states_visited_mean: (f64, f64),
}

/// The thesis's numbers (its section 4, as docs/experiment.md quotes them).
pub const THESIS_FIGURES: [ThesisFigures; 2] = [
    ThesisFigures {
        algorithm: Algorithm::Q,
        cumulative_reward_sum_mean: 15.0,
        cumulative_reward_sum_range: (14.5, 17.3),
        states_visited_mean: (16.4, 17.6),
    },
    ThesisFigures {
        algorithm: Algorithm::QHtn,
        cumulative_reward_sum_mean: 19.0,
        cumulative_reward_sum_range: (19.0, 21.0),
        states_visited_mean: (6.2, 7.5),
    },
];

#[cfg(test)]
mod tests {
    use super::*;

    fn short_experiment() -> Config {
        Config::load(None, &["duration_s=60.0".into()]).unwrap()
    }

    #[test]
    fn results_do_not_depend_on_threads_or_on_the_other_algorithms() {
        let config = short_experiment();
        let specs = episode_specs(&config);
        assert_eq!(specs.len(), 4 * 30);
        let one = run_episodes(&config, &specs[..40], 1, &|_| {});
        let two = run_episodes(&config, &specs[..40], 2, &|_| {});
        assert_eq!(one, two);
        // q_htn alone gives the same q_htn episodes as the full list.
        let mut only = config.clone();
        only.experiment.algorithms = vec![Algorithm::QHtn];
        let alone = run_episodes(&only, &episode_specs(&only)[..5], 2, &|_| {});
        assert_eq!(alone[..], one[30..35]);
    }

    #[test]
    fn summary_has_every_algorithm_comparisons_and_claims() {
        let mut config = short_experiment();
        config.experiment.start_points.truncate(4);
        let specs = episode_specs(&config);
        let episodes = run_episodes(&config, &specs, 0, &|_| {});
        let s = summarize(&config, &episodes);
        assert_eq!(s.algorithms.len(), 4);
        assert!(s.algorithms.iter().all(|a| a.episodes == 12 && a.states_visited.len() == 2));
        // q_htn vs q, random, htn_only and q vs random: 4 pairs x 3 metrics.
        assert_eq!(s.comparisons.len(), 12);
        assert_eq!(s.claims.len(), 3);
        for c in &s.comparisons {
            for p in [c.welch_p, c.mann_whitney_p, c.brown_forsythe_p] {
                assert!((0.0..=1.0).contains(&p), "{c:?}");
            }
        }
        let q_htn = &s.algorithms[1];
        assert!(q_htn.source_shares.planner > 0.5, "{:?}", q_htn.source_shares);
        let random = &s.algorithms[2];
        assert_eq!(random.source_shares.random, 1.0);
    }
}
