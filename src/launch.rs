//! `perpetua launch`: the four nodes of one episode as separate processes
//! over DDS, with the world file and per-node parameters; supervised, shut
//! down cleanly at the end of `--duration` or on Ctrl-C, and the node that
//! died named if one does.

use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _};
use clap::Args;
use perpetua_agent::Algorithm;
use perpetua_engine::seeds::{stream_seed, Component};

use crate::ConfigArgs;

#[derive(Args, Debug, Clone)]
pub(crate) struct LaunchArgs {
    /// The algorithm of every controller: q, q_htn, random or htn_only.
    #[arg(long, default_value = "q_htn")]
    algorithm: String,
    /// Episode length, simulated seconds (default: the configuration's, 300).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Real-time factor of the physics: simulated seconds per wall second (0: as fast as possible).
    #[arg(long, value_name = "X", default_value_t = 1.0)]
    rtf: f64,
    /// Experiment seed (default: the configuration's); the nodes' streams derive from it as the experiment's do.
    #[arg(long)]
    seed: Option<u64>,
    /// Which start set of the configuration (0: the first ordered pair).
    #[arg(long, value_name = "K", default_value_t = 0)]
    start_set: usize,
    /// Service mapping of the nodes: enhanced (Fast DDS, Jazzy's default) or cyclone.
    #[arg(long, default_value = "enhanced")]
    service_mapping: String,
    #[command(flatten)]
    config: ConfigArgs,
}

/// A YAML flow sequence of strings, for `-p name:=[...]`.
fn yaml_strings(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|s| format!("'{}'", s.replace('\'', "''"))).collect();
    format!("[{}]", quoted.join(", "))
}

fn yaml_list<T: std::fmt::Display>(items: &[T]) -> String {
    let items: Vec<String> = items.iter().map(T::to_string).collect();
    format!("[{}]", items.join(", "))
}

struct Running {
    name: String,
    child: Child,
}

fn stop_all(nodes: &mut [Running]) {
    for n in nodes.iter_mut() {
        if let Ok(None) = n.child.try_wait() {
            // SIGINT, as ros2 launch sends, then SIGKILL after a grace period.
            unsafe { libc::kill(n.child.id() as i32, libc::SIGINT) };
        }
    }
    let deadline = Instant::now() + Duration::from_secs(5);
    for n in nodes.iter_mut() {
        while let Ok(None) = n.child.try_wait() {
            if Instant::now() > deadline {
                let _ = n.child.kill();
                let _ = n.child.wait();
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "an unknown status".into(),
    }
}

pub(crate) fn run(args: &LaunchArgs) -> anyhow::Result<()> {
    let mut extra = Vec::new();
    if let Some(seed) = args.seed {
        extra.push(format!("seed={seed}"));
    }
    if let Some(d) = args.duration {
        extra.push(format!("duration_s={d:?}"));
    }
    let config = args.config.load(&extra)?;
    let algorithm = Algorithm::from_name(&args.algorithm).map_err(|e| anyhow!("--algorithm: {e}"))?;
    if !(args.rtf >= 0.0 && args.rtf.is_finite()) {
        bail!("--rtf {} must be a finite number >= 0 (0: as fast as possible)", args.rtf);
    }
    perpetua_ros::service_mapping(&args.service_mapping)?;
    let sets = config.start_sets();
    let starts = sets.get(args.start_set).ok_or_else(|| {
        anyhow!(
            "--start-set {} is out of range; the configuration has {} start sets (0 to {})",
            args.start_set,
            sets.len(),
            sets.len() - 1
        )
    })?;
    let grid = &config.world.grid;
    let n = starts.len();
    let seed = |c| stream_seed(config.seed, algorithm, grid, starts, c) as i64;
    let world_file = match &args.config.world {
        Some(p) => std::fs::canonicalize(p)
            .with_context(|| format!("world file {}", p.display()))?
            .display()
            .to_string(),
        None => String::new(),
    };
    let common = |name: &str| -> Vec<String> {
        vec![
            "--ros-args".into(),
            "-r".into(),
            format!("__node:={name}"),
            "-p".into(),
            format!("world_file:='{world_file}'"),
            "-p".into(),
            format!("set:={}", yaml_strings(&[args.config.set.clone(), extra.clone()].concat())),
        ]
    };
    let flat_starts: Vec<f64> =
        starts.iter().flat_map(|&c| grid.position(c).iter().copied().collect::<Vec<_>>()).collect();
    let mut specs: Vec<(String, Vec<String>)> = Vec::new();
    let mut physics = common("physics");
    physics.extend([
        "-p".into(),
        format!("starts:={}", yaml_list(&flat_starts.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>())),
        "-p".into(),
        format!(
            "noise_seeds:={}",
            yaml_list(&(0..n).map(|u| seed(Component::Physics(u))).collect::<Vec<_>>())
        ),
        "-p".into(),
        format!("real_time_factor:={:?}", args.rtf),
        "-p".into(),
        format!("duration_s:={:?}", config.duration_s),
    ]);
    specs.push(("physics".into(), physics));
    let mut server = common("action_server");
    server.extend([
        "-p".into(),
        format!("uavs:={n}"),
        "-p".into(),
        format!("service_mapping:={}", args.service_mapping),
    ]);
    specs.push(("action_server".into(), server));
    for uav in 0..n {
        let name = format!("uav_controller_{uav}");
        let mut c = common(&name);
        c.extend([
            "-p".into(),
            format!("uav_id:={uav}"),
            "-p".into(),
            format!("uavs:={n}"),
            "-p".into(),
            format!("algorithm:={algorithm}"),
            "-p".into(),
            format!("seed:={}", seed(Component::Agent(uav))),
            "-p".into(),
            format!("service_mapping:={}", args.service_mapping),
        ]);
        specs.push(("uav_controller".into(), c));
    }

    let exe: PathBuf = std::env::current_exe().context("finding the perpetua executable")?;
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst))
            .context("installing the Ctrl-C handler")?;
    }
    eprintln!(
        "perpetua launch: {n} UAVs, {algorithm}, {} s at real-time factor {}, ROS_DOMAIN_ID={}",
        config.duration_s,
        args.rtf,
        std::env::var("ROS_DOMAIN_ID").unwrap_or_else(|_| "0".into())
    );
    let mut nodes: Vec<Running> = Vec::new();
    // Servers before clients, physics last, so that the first ticks meet
    // matched readers.
    let order = [1usize].into_iter().chain(2..specs.len()).chain([0]);
    for i in order {
        let (program, node_args) = &specs[i];
        let name = node_args[2].trim_start_matches("__node:=").to_owned();
        let child = Command::new(&exe)
            .arg("node")
            .arg(program)
            .args(node_args)
            .spawn()
            .with_context(|| format!("starting node {name}"))?;
        nodes.push(Running { name, child });
    }
    let started = Instant::now();
    let outcome = loop {
        if stop.load(Ordering::SeqCst) {
            break Ok("stopped by Ctrl-C".to_owned());
        }
        let mut ended = None;
        for n in nodes.iter_mut() {
            if let Some(status) = n.child.try_wait()? {
                ended = Some((n.name.clone(), status));
                break;
            }
        }
        match ended {
            Some((name, status)) if name == "physics" && status.success() => {
                break Ok(format!(
                    "episode complete after {:.1} s of wall time",
                    started.elapsed().as_secs_f64()
                ))
            }
            Some((name, status)) => break Err(anyhow!("node {name} died with {}", describe(status))),
            None => std::thread::sleep(Duration::from_millis(50)),
        }
    };
    stop_all(&mut nodes);
    let message = outcome?;
    eprintln!("perpetua launch: {message}");
    Ok(())
}
