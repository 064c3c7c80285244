//! `perpetua bench`: wall time of the experiment on one thread and on all
//! cores, simulated seconds per wall second, HTN plans per second, and
//! the proximity index against its brute-force baseline. Each figure is
//! the median of `--repeats` runs; ratios compare runs made in the same
//! process, minutes apart at most, since these machines are noisy.

use std::hint::black_box;
use std::rc::Rc;
use std::time::{Duration, Instant};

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
    /// Measure the graph over DDS instead: the highest real-time factor it keeps up with, and the latency from a
    /// setpoint to the state update it causes (starts node processes on ROS_DOMAIN_ID, loopback only).
    #[arg(long)]
    dds: bool,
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
                    black_box(index.for_each_within(q, r, |id, d2| {
                        black_box((id, d2.sqrt()));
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
    if args.dds {
        return dds(&config, args);
    }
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
    bags(&config, args.repeats)?;
    Ok(())
}

/// One episode recorded to a bag: the writer's throughput and the bag's
/// size per simulated second, against the same episode unrecorded.
fn bags(config: &Config, repeats: usize) -> anyhow::Result<()> {
    use perpetua_engine::{Engine, EpisodeSpec, NoObserver};
    use perpetua_graph::recorder::BagRecorder;
    let spec = EpisodeSpec { algorithm: Algorithm::QHtn, starts: config.start_sets()[0].clone() };
    let plain = time_it(repeats, || {
        black_box(Engine::new(config, spec.clone()).run(&mut NoObserver));
    });
    let dir = std::env::temp_dir().join(format!("perpetua-bench-bags-{}", std::process::id()));
    let mut messages = 0u64;
    let mut bytes = 0u64;
    let recorded = time_it(repeats, || {
        let _ = std::fs::remove_dir_all(&dir);
        let mut rec = Some(
            BagRecorder::create(&dir, spec.starts.len(), spec.algorithm)
                .expect("a bag in the temporary directory"),
        );
        Engine::new(config, spec.clone()).run(&mut rec);
        let summary = rec.take().expect("made").finish().expect("finished");
        messages = summary.counts.iter().sum();
        bytes = std::fs::read_dir(&dir)
            .expect("the bag")
            .filter_map(|e| e.ok())
            .filter_map(|e| e.metadata().ok())
            .map(|m| m.len())
            .sum();
    });
    let _ = std::fs::remove_dir_all(&dir);
    let writer_s = (recorded - plain).max(1e-9);
    println!(
        "\nBags: one {} s q_htn episode recorded in process (zstd chunks, flushed every simulated second):\n",
        config.duration_s
    );
    println!("| messages | bag bytes | bytes / simulated s | episode wall s, unrecorded | recorded | recorder messages / s |");
    println!("|---|---|---|---|---|---|");
    println!(
        "| {messages} | {bytes} | {:.0} | {plain:.4} | {recorded:.4} | {:.0} |",
        bytes as f64 / config.duration_s,
        messages as f64 / writer_s
    );
    Ok(())
}

/// The graph over DDS: the baseline round trip, latency, real-time
/// factors and lockstep against the in-process decisions, and an idle
/// node's CPU.
fn dds(config: &Config, args: &BenchArgs) -> anyhow::Result<()> {
    use crate::launch::{
        node_commands, spawn, spawn_stamping, stop_all, stop_flag, supervise, world_file_arg, CheckpointDir,
        Episode, Pacing,
    };
    use perpetua_engine::{run_episode, EpisodeSpec};
    use perpetua_ros::bench::{round_trip, setpoint_to_state, Latencies};
    use perpetua_ros::hop_trace;
    use perpetua_ros::observer::EpisodeWatcher;

    let stop = stop_flag()?;
    let domain = perpetua_ros::runtime::domain_id_from_env()?;
    let world_file = world_file_arg(&args.config)?;
    println!("perpetua bench --dds: ROS_DOMAIN_ID {domain}, loopback\n");
    let quantiles = |l: &Latencies| {
        format!(
            "p50 {:.0} us, p90 {:.0} us, p99 {:.0} us, max {:.0} us",
            l.quantile(0.5),
            l.quantile(0.9),
            l.quantile(0.99),
            l.quantile(1.0)
        )
    };

    // The baseline: a bare ros2-client round trip, in this run.
    let rtt = round_trip(domain, 1000, None)?;
    println!(
        "ros2-client round trip (2 hops, echo on its own participant), 1000 samples: {}",
        quantiles(&rtt)
    );
    // The same, each ping after the processes slept: as a decision's hops
    // come in a graph that waits between ticks.
    let idle = Duration::from_millis(20);
    let rtt_idle = round_trip(domain, 200, Some(idle))?;
    println!(
        "the same, each ping {} ms after the last pong, 200 samples: {}; p50 = {:.2} x back to back",
        idle.as_millis(),
        quantiles(&rtt_idle),
        rtt_idle.quantile(0.5) / rtt.quantile(0.5)
    );

    // Latency: the physics follows this process's clock; the action server
    // publishes every tick's state.
    let world = if world_file.is_empty() { String::new() } else { world_file.clone() };
    let ros_args = |extra: &[&str]| -> Vec<String> {
        let mut v = vec!["--ros-args".to_owned(), "-p".into(), format!("world_file:='{world}'")];
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let cmds = vec![
        (
            "action_server".to_owned(),
            "action_server".to_owned(),
            ros_args(&["-p", "uavs:=1", "-p", "state_period_s:=0.0"]),
        ),
        (
            "physics".to_owned(),
            "physics".to_owned(),
            ros_args(&["-p", "starts:=[-2.0, 1.0, 2.0]", "-p", "clock_source:=external"]),
        ),
    ];
    let mut nodes = spawn(&cmds, Some(domain), true)?;
    let result = setpoint_to_state(domain, config.physics.dt, 1000);
    stop_all(&mut nodes);
    let latency = result?;
    println!(
        "setpoint -> state (3 hops: clock -> physics -> pose -> action server -> state), 1000 samples: {}; \
         p50 = {:.2} x the round trip's",
        quantiles(&latency),
        latency.quantile(0.5) / rtt.quantile(0.5)
    );

    // Pacing: the graph's decisions against the in-process engine's.
    println!("\nq_htn from start set 0; wall time from the first state to the physics' exit:\n");
    println!(
        "| pacing | sim s | wall s | sim s / wall s | decisions (DDS) | decisions (in-process) | ratio | pops (DDS / in-process) | decision delay, ticks: p50 / max |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    // The last two rows keep checkpoints as `perpetua launch` does
    // (`CheckpointDir`: in memory-backed storage), written before the
    // nodes' outputs go out.
    let rows = [1.0, 5.0, 10.0, 20.0, 50.0, 100.0]
        .map(|x| (Pacing::RealTime(x), 20.0, false))
        .into_iter()
        .chain([(Pacing::RealTime(0.0), 200.0, false), (Pacing::Lockstep, 200.0, false)])
        .chain([50.0, 100.0].map(|x| (Pacing::RealTime(x), 20.0, true)));
    let mut hop_rows = Vec::new();
    for (pacing, sim_s, checkpointed) in rows {
        let checkpoints = checkpointed.then(|| CheckpointDir::new("bench")).transpose()?;
        let mut c = config.clone();
        c.duration_s = sim_s;
        let spec = EpisodeSpec { algorithm: Algorithm::QHtn, starts: c.start_sets()[0].clone() };
        let inproc = run_episode(&c, spec.clone());
        let inproc_decisions: u64 = inproc.last().uavs.iter().map(|u| u.decisions).sum();
        let mut watcher = EpisodeWatcher::new(domain, spec.starts.len())?;
        let episode = Episode {
            config: &c,
            world_file: world_file.clone(),
            sets: [args.config.set.clone(), vec![format!("duration_s={sim_s:?}")]].concat(),
            algorithm: spec.algorithm,
            starts: &spec.starts,
            pacing,
            service_mapping: "enhanced".into(),
            checkpoints: checkpoints.as_ref().map(CheckpointDir::path),
        };
        // The nodes stamp the steps of their decisions (perpetua_ros::hop_trace)
        // into a directory of the row's, removed with it as checkpoints are.
        let row_stamps = CheckpointDir::new("bench-hops")?;
        let mut nodes =
            spawn_stamping(&node_commands(&episode), Some(domain), true, Some(row_stamps.path()))?;
        let outcome = supervise(&mut nodes, stop, false, &mut watcher);
        let ended = Instant::now();
        watcher.drain(std::time::Duration::from_millis(300), std::time::Duration::from_secs(3))?;
        stop_all(&mut nodes);
        if !outcome? {
            return Ok(());
        }
        let wall = watcher.first_state().map_or(f64::NAN, |t| ended.duration_since(t).as_secs_f64());
        let r = watcher.result(&c, spec.clone());
        let decisions: u64 = r.last().uavs.iter().map(|u| u.decisions).sum();
        // How long each decision's move waited to start, in ticks: 0 in
        // process; with a real-time factor the clock runs on meanwhile.
        let mut delays = watcher.decision_delays();
        delays.sort_by(f64::total_cmp);
        let ticks = |q: f64| {
            let i = ((delays.len() as f64 - 1.0) * q).round() as usize;
            delays.get(i).map_or("-".to_owned(), |d| format!("{:.0}", d / c.physics.dt))
        };
        let label = match pacing {
            Pacing::RealTime(0.0) => "as fast as possible".to_owned(),
            Pacing::RealTime(x) => format!("real-time factor {x}"),
            Pacing::Lockstep => "lockstep".to_owned(),
        } + if checkpointed { ", checkpoints as launch keeps them" } else { "" };
        let tick_us = match pacing {
            Pacing::RealTime(x) if x > 0.0 => Some(c.physics.dt / x * 1e6),
            _ => None,
        };
        let hops = hop_trace::read_dir(row_stamps.path()).map_err(|e| {
            anyhow::anyhow!("reading the nodes' decision-step stamps in {}: {e}", row_stamps.path().display())
        })?;
        hop_rows.push((label.clone(), tick_us, hop_trace::decisions(&hops)));
        println!(
            "| {label} | {sim_s} | {wall:.2} | {:.1} | {decisions} | {inproc_decisions} | {:.2} | {} / {} | {} / {} |",
            sim_s / wall,
            decisions as f64 / inproc_decisions as f64,
            r.pops_sum(),
            inproc.pops_sum(),
            ticks(0.5),
            ticks(1.0)
        );
    }

    print_decision_hops(&hop_rows);

    // An idle graph: the action server and the physics with no controller,
    // so no goal: at real-time factor 1 the physics still ticks (50 a second,
    // each pose through the laws); in lockstep it waits at tick 0 for goals,
    // and nothing moves.
    println!("\nIdle: the action server and the physics with no controller (no goal), {IDLE_S} s each:\n");
    println!("| physics | action_server, % of a core | physics, % of a core |");
    println!("|---|---|---|");
    for pacing in [Pacing::RealTime(1.0), Pacing::Lockstep] {
        let (server, physics) = idle_cpu(config, args, &world_file, domain, pacing, stop)?;
        let label = match pacing {
            Pacing::Lockstep => "lockstep, waiting for a goal at tick 0",
            _ => "real-time factor 1, ticking",
        };
        println!("| {label} | {server:.2} | {physics:.2} |");
    }
    Ok(())
}

/// Where each row's decisions spent their wall time, step by step: the
/// median of each step over the row's decisions (a step's median, not a
/// share of the total's).
fn print_decision_hops(rows: &[(String, Option<f64>, Vec<perpetua_ros::hop_trace::DecisionHops>)]) {
    use perpetua_ros::bench::Latencies;
    use perpetua_ros::hop_trace::DecisionHops;
    println!(
        "\nWhere a decision's wall time goes, us, median over the row's decisions (each node stamps the steps; \
         from the physics' tick that ends a move to the physics taking the next move's setpoint):\n"
    );
    println!(
        "| pacing | wall tick | decisions | tick -> pose at server | -> result out | -> result at controller | \
         decides, goal out | -> goal at server | -> setpoint out | -> setpoint at physics | total | total, ticks |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (label, tick_us, decisions) in rows {
        let median = |f: fn(&DecisionHops) -> f64| {
            (!decisions.is_empty())
                .then(|| Latencies::sorted(decisions.iter().map(f).collect()).quantile(0.5))
        };
        let us = |f: fn(&DecisionHops) -> f64| median(f).map_or("-".to_owned(), |m| format!("{m:.0}"));
        let ticks = match (median(|d| d.total), tick_us) {
            (Some(total), Some(tick)) => format!("{:.1}", total / tick),
            _ => "-".to_owned(),
        };
        println!(
            "| {label} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {ticks} |",
            tick_us.map_or("-".to_owned(), |t| format!("{t:.0}")),
            decisions.len(),
            us(|d| d.pose),
            us(|d| d.server_result),
            us(|d| d.result),
            us(|d| d.decide),
            us(|d| d.goal),
            us(|d| d.server_setpoint),
            us(|d| d.setpoint),
            us(|d| d.total),
        );
    }
}

/// How long an idle graph is measured, s.
const IDLE_S: f64 = 10.0;

/// The CPU of the action server and the physics, % of a core over
/// `IDLE_S`, running with no controller at `pacing`.
fn idle_cpu(
    config: &Config,
    args: &BenchArgs,
    world_file: &str,
    domain: u16,
    pacing: crate::launch::Pacing,
    stop: &std::sync::atomic::AtomicBool,
) -> anyhow::Result<(f64, f64)> {
    use crate::launch::{node_commands, spawn, stop_all, Episode};
    use perpetua_ros::bench::cpu_time;
    use perpetua_ros::observer::EpisodeWatcher;

    let mut c = config.clone();
    c.duration_s = 0.0;
    let starts = c.start_sets()[0].clone();
    let episode = Episode {
        config: &c,
        world_file: world_file.to_owned(),
        sets: args.config.set.clone(),
        algorithm: Algorithm::QHtn,
        starts: &starts,
        pacing,
        service_mapping: "enhanced".into(),
        checkpoints: None,
    };
    // With no controller there is no first goal: the physics ticks from the
    // start.
    let cmds: Vec<_> = node_commands(&episode)
        .into_iter()
        .filter(|(_, program, _)| program != "uav_controller")
        .map(|(name, program, mut args)| {
            if program == "physics" {
                args.extend(["-p".into(), "start_with_goals:=false".into()]);
            }
            (name, program, args)
        })
        .collect();
    let mut watcher = EpisodeWatcher::new(domain, starts.len())?;
    let mut nodes = spawn(&cmds, Some(domain), true)?;
    // From the first state on: the graph is up.
    let warming = Instant::now();
    while watcher.first_state().is_none() && warming.elapsed() < Duration::from_secs(10) {
        watcher.poll();
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(500));
    let pid = |name: &str| nodes.iter().find(|n| n.name() == name).map(|n| n.pid()).expect("started");
    let (server, physics) = (pid("action_server"), pid("physics"));
    let before = (cpu_time(server)?, cpu_time(physics)?);
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs_f64(IDLE_S) && !stop.load(std::sync::atomic::Ordering::SeqCst)
    {
        watcher.poll();
        std::thread::sleep(Duration::from_millis(50));
    }
    let wall = start.elapsed().as_secs_f64();
    let after = (cpu_time(server)?, cpu_time(physics)?);
    stop_all(&mut nodes);
    let share = |a: Duration, b: Duration| (a - b).as_secs_f64() / wall * 100.0;
    Ok((share(after.0, before.0), share(after.1, before.1)))
}
