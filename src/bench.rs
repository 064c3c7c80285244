//! `perpetua bench`: wall time of the experiment on one thread and on all
//! cores, simulated seconds per wall second, HTN plans per second, and
//! the proximity index against its brute-force baseline. Each figure is
//! the median of `--repeats` runs; ratios compare runs made in the same
//! process, minutes apart at most, since these machines are noisy.

use std::hint::black_box;
use std::rc::Rc;
use std::time::Instant;

use clap::Args;
use nalgebra::Point3;
use perpetua_agent::planner_domain::{self, PlanningFacts};
use perpetua_agent::Algorithm;
use perpetua_engine::{episode_specs, run_episodes, Config};
use perpetua_world::{Cell, OtherUav, ProximityIndex};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::ConfigArgs;

#[derive(Args, Debug)]
pub(crate) struct BenchArgs {
    /// Runs of each measurement; the median is reported.
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Largest proximity-index size (a power of ten).
    #[arg(long, default_value_t = 100_000)]
    max_bubbles: usize,
    #[command(flatten)]
    config: ConfigArgs,
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

fn time_it(repeats: usize, mut f: impl FnMut()) -> f64 {
    median(
        (0..repeats.max(1))
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

fn experiment(config: &Config, algorithms: &[Algorithm], repeats: usize) {
    let mut c = config.clone();
    c.experiment.algorithms = algorithms.to_vec();
    let specs = episode_specs(&c);
    let sim_s = specs.len() as f64 * c.duration_s;
    let names: Vec<&str> = algorithms.iter().map(|a| a.name()).collect();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let one = time_it(repeats, || {
        black_box(run_episodes(&c, &specs, 1, &|_| {}));
    });
    let all = time_it(repeats, || {
        black_box(run_episodes(&c, &specs, cores, &|_| {}));
    });
    println!(
        "| {} | {} | {:.3} | {:.3} | {:.2}x | {:.0} | {:.0} |",
        names.join(", "),
        specs.len(),
        one,
        all,
        one / all,
        sim_s / one,
        sim_s / all
    );
}

/// 1,000 random planning states of the configured world: a random
/// way-point for the planning UAV, the other UAVs at random way-points with
/// random targets or none, random bubble availability.
fn planning_states(config: &Config, rng: &mut ChaCha8Rng) -> Vec<(Cell, PlanningFacts)> {
    let grid = &config.world.grid;
    let cells: Vec<Cell> = grid.cells().collect();
    let bubbles: Vec<Cell> =
        config.world.bubbles.iter().map(|b| grid.nearest_cell(&Point3::from(b.position))).collect();
    (0..1000)
        .map(|_| {
            let me = cells[rng.random_range(0..cells.len())];
            let others = (1..config.experiment.uavs)
                .map(|uav| {
                    let waypoint = cells[rng.random_range(0..cells.len())];
                    let target = rng.random_bool(0.5).then(|| cells[rng.random_range(0..cells.len())]);
                    OtherUav { uav, waypoint, target }
                })
                .collect();
            let facts = PlanningFacts {
                grid: grid.clone(),
                bubbles: bubbles.clone(),
                available: bubbles.iter().map(|_| rng.random_bool(0.6)).collect(),
                others,
                horizon: config.agent.planner_horizon,
            };
            (me, facts)
        })
        .collect()
}

fn planner(config: &Config, repeats: usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let states = planning_states(config, &mut rng);
    let found = states.iter().filter(|(me, f)| planner_domain::plan(0, *me, f.clone()).is_some()).count();
    // The planning state shares the facts by reference count; what is
    // timed is the search alone.
    let facts: Vec<(Cell, Rc<PlanningFacts>)> = states.into_iter().map(|(c, f)| (c, Rc::new(f))).collect();
    let rounds = 200;
    let secs = time_it(repeats, || {
        for _ in 0..rounds {
            for (me, f) in &facts {
                black_box(planner_domain::plan(0, *me, Rc::clone(f)));
            }
        }
    });
    let plans = (rounds * facts.len()) as f64;
    println!(
        "HTN planner: {:.0} plans/s ({:.0} ns/plan) over 1,000 random planning states of the configured world \
         ({} of them have a plan)",
        plans / secs,
        secs / plans * 1e9,
        found
    );
}

fn proximity(max_bubbles: usize, repeats: usize) {
    println!("\nProximity index (sorted by x, two binary searches, exact check) against brute force;");
    println!(
        "random points at a constant density of 10 per metre of x in a box n/10 x 10 x 10 m, r = 0.98 m:\n"
    );
    println!("| bubbles n | mean window k | index ns/query | brute force ns/query | brute / index |");
    println!("|---|---|---|---|---|");
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut n = 10;
    while n <= max_bubbles {
        let len_x = n as f64 / 10.0;
        let point = |rng: &mut ChaCha8Rng| {
            Point3::new(
                rng.random_range(0.0..len_x),
                rng.random_range(0.0..10.0),
                rng.random_range(0.0..10.0),
            )
        };
        let points: Vec<Point3<f64>> = (0..n).map(|_| point(&mut rng)).collect();
        let queries: Vec<Point3<f64>> = (0..1000).map(|_| point(&mut rng)).collect();
        let index = ProximityIndex::new(&points);
        let r = 0.98;
        let k: usize = queries.iter().map(|q| index.x_window(q.x, r).len()).sum();
        let rounds = (2_000_000 / (n + 200)).max(1);
        let indexed = time_it(repeats, || {
            for _ in 0..rounds * 10 {
                for q in &queries {
                    black_box(index.for_each_within(q, r, |id, d| {
                        black_box((id, d));
                    }));
                }
            }
        }) / (rounds * 10 * queries.len()) as f64;
        let brute = time_it(repeats, || {
            for _ in 0..rounds {
                for q in &queries {
                    black_box(index.within_brute_force(q, r));
                }
            }
        }) / (rounds * queries.len()) as f64;
        println!(
            "| {n} | {:.1} | {:.1} | {:.1} | {:.1}x |",
            k as f64 / queries.len() as f64,
            indexed * 1e9,
            brute * 1e9,
            brute / indexed
        );
        n *= 10;
    }
}

pub(crate) fn run(args: &BenchArgs) -> anyhow::Result<()> {
    let config = args.config.load(&[])?;
    println!(
        "perpetua bench: seed {}, {} s episodes, median of {} runs, {} cores\n",
        config.seed,
        config.duration_s,
        args.repeats,
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    println!("| algorithms | episodes | wall s, 1 thread | wall s, all cores | speed-up | sim s / wall s, 1 thread | sim s / wall s, all cores |");
    println!("|---|---|---|---|---|---|---|");
    experiment(&config, &[Algorithm::Q, Algorithm::QHtn], args.repeats);
    experiment(&config, &Algorithm::ALL, args.repeats);
    println!();
    planner(&config, args.repeats);
    proximity(args.max_bubbles, args.repeats);
    Ok(())
}
