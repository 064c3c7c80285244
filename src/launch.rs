//! `perpetua launch`: the four nodes of one episode as separate processes
//! over DDS, with the world file and per-node parameters; supervised, shut
//! down cleanly at the end of `--duration` or on Ctrl-C, and the node that
//! died named if one does.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _};
use clap::Args;
use perpetua_agent::Algorithm;
use perpetua_engine::seeds::{stream_seed, Component};
use perpetua_ros::observer::EpisodeWatcher;
use perpetua_ros::wait::{self, Events};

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
    #[arg(long, value_name = "X", default_value_t = 1.0, conflicts_with = "lockstep")]
    rtf: f64,
    /// Lockstep: the physics steps only when the action server has handled the last tick (as fast as the graph can).
    #[arg(long)]
    lockstep: bool,
    /// Experiment seed (default: the configuration's); the nodes' streams derive from it as the experiment's do.
    #[arg(long)]
    seed: Option<u64>,
    /// Which start set of the configuration (0: the first ordered pair).
    #[arg(long, value_name = "K", default_value_t = 0)]
    start_set: usize,
    /// Record the episode into this new bag directory (default: bags/launch_<unix seconds>).
    #[arg(long, value_name = "DIR", conflicts_with = "no_record")]
    record: Option<PathBuf>,
    /// Do not record the episode.
    #[arg(long)]
    no_record: bool,
    /// Service mapping of the nodes: enhanced (Fast DDS, Jazzy's default) or cyclone.
    #[arg(long, default_value = "enhanced")]
    service_mapping: String,
    /// Start a node that dies again, with its arguments, as ROS 2 launch's respawn does; it resumes the episode from its checkpoint.
    #[arg(long)]
    respawn: bool,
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

pub(crate) struct Running {
    name: String,
    child: Child,
    /// How it was started, to start it again.
    command: Option<Start>,
    /// When it was started again, lately.
    respawns: Vec<Instant>,
}

/// How a supervised process is started, and started again.
enum Start {
    Node(NodeCommand),
    Recorder(RecorderCommand),
}

impl Start {
    fn spawn(&mut self, name: &str) -> anyhow::Result<Child> {
        match self {
            Start::Node(command) => command.spawn(name),
            Start::Recorder(command) => command.spawn(),
        }
    }
}

/// The recorder of a launch. A bag is written once, so a recorder started
/// again records into a bag of its own beside the first: the first bag's
/// directory with `.1`, `.2`, ... after its name.
struct RecorderCommand {
    dir: PathBuf,
    uavs: usize,
    /// The bags it was started into, the first first.
    bags: Vec<PathBuf>,
    /// The read end of the pipe on which the recorder last started says it
    /// is ready (`perpetua_ros::bag_nodes::READY_FD_ENV`).
    ready: Option<OwnedFd>,
}

/// How long launch waits for the recorder to be ready before it starts the
/// nodes regardless.
const RECORDER_READY_WAIT: Duration = Duration::from_secs(10);

impl RecorderCommand {
    fn spawn(&mut self) -> anyhow::Result<Child> {
        let bag = match self.bags.len() {
            0 => self.dir.clone(),
            n => {
                let mut name = self.dir.file_name().unwrap_or_default().to_owned();
                name.push(format!(".{n}"));
                self.dir.with_file_name(name)
            }
        };
        let exe = std::env::current_exe().context("finding the perpetua executable")?;
        let mut cmd = Command::new(exe);
        cmd.arg("record").arg("--out").arg(&bag).arg("--uavs").arg(self.uavs.to_string());
        perpetua::die_with_parent(&mut cmd);
        let (read, write) = pipe().context("making the recorder's ready pipe")?;
        let write_fd = write.as_raw_fd();
        // SAFETY: fcntl is async-signal-safe, as a function run between
        // fork and exec must be. Only the recorder's copy of the write end
        // is kept across exec: the other children never get it.
        unsafe {
            cmd.pre_exec(move || {
                if libc::fcntl(write_fd, libc::F_SETFD, 0) == 0 {
                    Ok(())
                } else {
                    Err(std::io::Error::last_os_error())
                }
            });
        }
        cmd.env(perpetua_ros::bag_nodes::READY_FD_ENV, write_fd.to_string());
        let child = cmd.spawn().context("starting the recorder")?;
        drop(write);
        self.ready = Some(read);
        if !self.bags.is_empty() {
            eprintln!("perpetua launch: the recorder records on into {}", bag.display());
        }
        self.bags.push(bag);
        Ok(child)
    }
}

/// A pipe, both ends closed on exec: (read, write).
fn pipe() -> std::io::Result<(OwnedFd, OwnedFd)> {
    let mut fds = [0 as RawFd; 2];
    // SAFETY: pipe2 fills two new descriptors, owned by nobody else.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: as above.
    Ok(unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) })
}

/// Waits until the recorder says it is ready (its readers exist, so that
/// the nodes' writers find them as they find each other), it ends (an
/// error with its status), a stop is requested (false) or
/// [`RECORDER_READY_WAIT`] passes.
fn wait_until_ready(recorder: &mut Child, ready: OwnedFd) -> anyhow::Result<bool> {
    use std::io::Read as _;
    let mut events = Events::new().context("waiting for the recorder")?;
    events.watch_fd(ready.as_raw_fd(), 0).context("waiting for the recorder")?;
    let deadline = Instant::now() + RECORDER_READY_WAIT;
    let woke = events.wait(Some(deadline))?;
    if woke.contains(&wait::STOP) {
        return Ok(false);
    }
    if woke.is_empty() {
        eprintln!(
            "perpetua launch: the recorder is not ready after {} s; starting the nodes",
            RECORDER_READY_WAIT.as_secs()
        );
        return Ok(true);
    }
    // A line, or the end of the pipe: the recorder has ended (a process's
    // files close before its exit status is there to be read).
    let mut said = [0u8; 6];
    let n = std::fs::File::from(ready).read(&mut said).unwrap_or(0);
    if n > 0 && said.starts_with(b"ready") {
        return Ok(true);
    }
    match wait::exit_by(recorder, Instant::now() + Duration::from_secs(5))? {
        Some(status) => bail!("the recorder ended with {} before it was ready", describe(status)),
        None => bail!("the recorder closed its ready pipe without a word and did not end"),
    }
}

/// A node program and its arguments, as spawned.
#[derive(Clone)]
struct NodeCommand {
    program: String,
    args: Vec<String>,
    domain: Option<u16>,
    quiet: bool,
    /// Where the node keeps its decision-step stamps, if it does
    /// (`perpetua_ros::hop_trace`).
    hop_trace: Option<PathBuf>,
}

impl NodeCommand {
    fn spawn(&self, name: &str) -> anyhow::Result<Child> {
        let exe: PathBuf = std::env::current_exe().context("finding the perpetua executable")?;
        let mut cmd = Command::new(&exe);
        cmd.arg("node").arg(&self.program).args(&self.args);
        if let Some(d) = self.domain {
            cmd.env("ROS_DOMAIN_ID", d.to_string());
        }
        if self.quiet {
            cmd.stderr(std::process::Stdio::null());
        }
        if let Some(dir) = &self.hop_trace {
            cmd.env(perpetua_ros::hop_trace::ENV, dir);
        }
        perpetua::die_with_parent(&mut cmd);
        cmd.spawn().with_context(|| format!("starting node {name}"))
    }
}

/// A directory of an episode's node checkpoints, removed with this value.
pub(crate) struct CheckpointDir(PathBuf);

impl CheckpointDir {
    /// A new, empty directory in memory-backed storage if the machine has
    /// it (`$XDG_RUNTIME_DIR`, else `/dev/shm`), else under the system's
    /// temporary directory.
    ///
    /// A checkpoint only has to outlive a node process, not the machine,
    /// and the nodes write one before their outputs go out (the action
    /// server twice per decision, the controller once): replacing a 21 KB
    /// file by a rename took 260-290 us on this machine's ext4, which
    /// allocates the new file's blocks at once when it replaces one, and
    /// 50 us on tmpfs. At real-time factor 50 that was a decision's delay
    /// of 5-7 ticks against 1 (BENCHMARKS.md, "A decision's delay, and
    /// checkpoints on tmpfs").
    pub(crate) fn new(label: &str) -> anyhow::Result<Self> {
        use std::sync::atomic::AtomicUsize;
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let n = NEXT.fetch_add(1, Ordering::SeqCst);
        let name = format!("perpetua-{label}-{}-{n}", std::process::id());
        let in_memory =
            [std::env::var_os("XDG_RUNTIME_DIR").map(PathBuf::from), Some(PathBuf::from("/dev/shm"))];
        let mut last_error = None;
        for root in in_memory.into_iter().flatten().filter(|r| r.is_dir()).chain([std::env::temp_dir()]) {
            let dir = root.join(&name);
            // Left by an earlier process of the same id: not this run's.
            let _ = std::fs::remove_dir_all(&dir);
            match std::fs::create_dir_all(&dir) {
                Ok(()) => {
                    // Once per process, in the storage it uses: `--engine
                    // dds` makes a directory per episode.
                    static SWEPT: std::sync::Once = std::sync::Once::new();
                    SWEPT.call_once(|| remove_stale_checkpoint_dirs(&root));
                    return Ok(Self(dir));
                }
                Err(e) => {
                    last_error = Some(anyhow::Error::new(e).context(format!("creating {}", dir.display())))
                }
            }
        }
        Err(last_error.expect("the temporary directory was tried"))
    }

    /// The directory.
    pub(crate) fn path(&self) -> &Path {
        &self.0
    }
}

/// Removes the checkpoint directories in `root` whose process is gone: a
/// launch that was killed (SIGKILL) could not remove its own, and memory
/// is where they are now. Only on a machine with `/proc`, and only names
/// of [`CheckpointDir`]'s form (`perpetua-LABEL-PID-N`); what cannot be
/// removed (another user's) is left.
fn remove_stale_checkpoint_dirs(root: &Path) {
    let proc = Path::new("/proc");
    if !proc.join("self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(root) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(rest) = name.to_str().and_then(|n| n.strip_prefix("perpetua-")) else { continue };
        let mut parts = rest.rsplitn(3, '-');
        let (Some(n), Some(pid), Some(label)) = (parts.next(), parts.next(), parts.next()) else { continue };
        let ours = ["launch", "dds", "bench"].contains(&label)
            && n.parse::<usize>().is_ok()
            && pid.parse::<u32>().is_ok_and(|p| p != std::process::id());
        if ours && !proc.join(pid).exists() {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

impl Drop for CheckpointDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

impl Running {
    /// The node's name.
    pub(crate) fn name(&self) -> &str {
        &self.name
    }

    /// Its process id.
    pub(crate) fn pid(&self) -> u32 {
        self.child.id()
    }
}

pub(crate) fn stop_all(nodes: &mut [Running]) {
    for n in nodes.iter_mut() {
        if let Ok(None) = n.child.try_wait() {
            // SIGINT, as ros2 launch sends, then SIGKILL after a grace period.
            unsafe { libc::kill(n.child.id() as i32, libc::SIGINT) };
        }
    }
    let deadline = Instant::now() + Duration::from_secs(5);
    for n in nodes.iter_mut() {
        if !matches!(wait::exit_by(&mut n.child, deadline), Ok(Some(_))) {
            let _ = n.child.kill();
            let _ = n.child.wait();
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

/// How the physics is paced.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Pacing {
    /// At a real-time factor (0: as fast as possible).
    RealTime(f64),
    /// In lockstep with the action server.
    Lockstep,
}

/// What one episode's nodes need.
pub(crate) struct Episode<'a> {
    pub(crate) config: &'a perpetua_engine::Config,
    /// The world file's absolute path, or empty for the embedded defaults.
    pub(crate) world_file: String,
    /// The configuration overrides, passed on to every node.
    pub(crate) sets: Vec<String>,
    pub(crate) algorithm: Algorithm,
    pub(crate) starts: &'a [perpetua_world::Cell],
    pub(crate) pacing: Pacing,
    pub(crate) service_mapping: String,
    /// Where the nodes keep their checkpoints, if they do.
    pub(crate) checkpoints: Option<&'a Path>,
}

/// The node programs of an episode with their arguments, in start order:
/// the action server, the controllers, then the physics, so that the first
/// ticks meet matched readers.
pub(crate) fn node_commands(e: &Episode) -> Vec<(String, String, Vec<String>)> {
    let config = e.config;
    let grid = &config.world.grid;
    let n = e.starts.len();
    let seed = |c| stream_seed(config.seed, e.algorithm, grid, e.starts, c) as i64;
    let common = |name: &str| -> Vec<String> {
        let mut args = vec![
            "--ros-args".into(),
            "-r".into(),
            format!("__node:={name}"),
            "-p".into(),
            format!("world_file:='{}'", e.world_file),
            "-p".into(),
            format!("set:={}", yaml_strings(&e.sets)),
        ];
        if let Some(dir) = e.checkpoints {
            let file = dir.join(format!("{name}.json"));
            args.extend(["-p".into(), format!("checkpoint:='{}'", file.display())]);
        }
        args
    };
    let lockstep = matches!(e.pacing, Pacing::Lockstep);
    let rtf = match e.pacing {
        Pacing::RealTime(x) => x,
        Pacing::Lockstep => 0.0,
    };
    let mut out = Vec::new();
    let mut server = common("action_server");
    server.extend([
        "-p".into(),
        format!("uavs:={n}"),
        "-p".into(),
        format!("service_mapping:={}", e.service_mapping),
        "-p".into(),
        format!("lockstep:={lockstep}"),
    ]);
    out.push(("action_server".to_owned(), "action_server".to_owned(), server));
    for uav in 0..n {
        let name = format!("uav_controller_{uav}");
        let mut c = common(&name);
        c.extend([
            "-p".into(),
            format!("uav_id:={uav}"),
            "-p".into(),
            format!("uavs:={n}"),
            "-p".into(),
            format!("algorithm:={}", e.algorithm),
            "-p".into(),
            format!("seed:={}", seed(Component::Agent(uav))),
            "-p".into(),
            format!("service_mapping:={}", e.service_mapping),
            "-p".into(),
            format!("lockstep:={lockstep}"),
        ]);
        out.push((name, "uav_controller".to_owned(), c));
    }
    let flat: Vec<String> = e
        .starts
        .iter()
        .flat_map(|&c| grid.position(c).iter().map(|v| format!("{v:?}")).collect::<Vec<_>>())
        .collect();
    let mut physics = common("physics");
    physics.extend([
        "-p".into(),
        format!("starts:={}", yaml_list(&flat)),
        "-p".into(),
        format!(
            "noise_seeds:={}",
            yaml_list(&(0..n).map(|u| seed(Component::Physics(u))).collect::<Vec<_>>())
        ),
        "-p".into(),
        format!("real_time_factor:={rtf:?}"),
        "-p".into(),
        format!("duration_s:={:?}", config.duration_s),
        "-p".into(),
        format!("lockstep:={lockstep}"),
        // An episode's clock starts when every UAV has its first goal, as
        // in the engine (in lockstep it does anyway).
        "-p".into(),
        format!("start_with_goals:={}", !lockstep),
    ]);
    out.push(("physics".to_owned(), "physics".to_owned(), physics));
    out
}

/// Starts the node programs, with `domain` as ROS_DOMAIN_ID if given.
pub(crate) fn spawn(
    commands: &[(String, String, Vec<String>)],
    domain: Option<u16>,
    quiet: bool,
) -> anyhow::Result<Vec<Running>> {
    spawn_stamping(commands, domain, quiet, None)
}

/// As [`spawn`], the nodes keeping their decision-step stamps in
/// `hop_trace` if given (`perpetua bench --dds`).
pub(crate) fn spawn_stamping(
    commands: &[(String, String, Vec<String>)],
    domain: Option<u16>,
    quiet: bool,
    hop_trace: Option<&Path>,
) -> anyhow::Result<Vec<Running>> {
    let mut nodes = Vec::new();
    for (name, program, args) in commands {
        let hop_trace = hop_trace.map(Path::to_path_buf);
        let command = NodeCommand { program: program.clone(), args: args.clone(), domain, quiet, hop_trace };
        let child = command.spawn(name)?;
        nodes.push(Running {
            name: name.clone(),
            child,
            command: Some(Start::Node(command)),
            respawns: Vec::new(),
        });
    }
    Ok(nodes)
}

/// A node that dies this often within [`RESPAWN_WINDOW`] is not started
/// again: it is failing, not being killed.
const RESPAWN_LIMIT: usize = 20;
const RESPAWN_WINDOW: Duration = Duration::from_secs(10);

/// What [`supervise`] waits on besides the children's exits: an episode
/// watcher's samples, or nothing more (a bare [`Events`]).
pub(crate) trait Watch {
    /// The poll the children's exits are added to.
    fn events(&mut self) -> &mut Events;
    /// Takes what woke the poll, other than an exit or a stop.
    fn on_events(&mut self) {}
}

impl Watch for Events {
    fn events(&mut self) -> &mut Events {
        self
    }
}

impl Watch for EpisodeWatcher {
    fn events(&mut self) -> &mut Events {
        EpisodeWatcher::events(self)
    }

    fn on_events(&mut self) {
        self.poll();
    }
}

/// Waits until the physics ends its episode (`Ok`), a node dies (`Err`
/// naming it; with `respawn`, it is started again instead, unless it keeps
/// dying), or `stop` is set; `watch` takes its events as they come. `stop`
/// is the flag of [`stop_flag`]: the requests that set it wake the wait.
pub(crate) fn supervise(
    nodes: &mut [Running],
    stop: &AtomicBool,
    respawn: bool,
    watch: &mut impl Watch,
) -> anyhow::Result<bool> {
    // A child's exit wakes the wait with its index as the token.
    let mut exits = Vec::with_capacity(nodes.len());
    for (i, n) in nodes.iter().enumerate() {
        exits.push(watch.events().watch_exit(&n.child, i).context("watching a node's exit")?);
    }
    watch.on_events();
    loop {
        if stop.load(Ordering::SeqCst) {
            return Ok(false);
        }
        for (i, n) in nodes.iter_mut().enumerate() {
            if let Some(status) = n.child.try_wait()? {
                if n.name == "physics" && status.success() {
                    return Ok(true);
                }
                let died = format!("node {} died with {}", n.name, describe(status));
                n.respawns.retain(|at| at.elapsed() < RESPAWN_WINDOW);
                match &mut n.command {
                    Some(command) if respawn && n.respawns.len() < RESPAWN_LIMIT => {
                        eprintln!("perpetua: {died}; starting it again");
                        n.child = command.spawn(&n.name)?;
                        exits[i] =
                            watch.events().watch_exit(&n.child, i).context("watching a node's exit")?;
                        n.respawns.push(Instant::now());
                    }
                    Some(_) if respawn => {
                        return Err(anyhow!(
                            "{died}, the {}th time in {} s; not starting it again",
                            RESPAWN_LIMIT + 1,
                            RESPAWN_WINDOW.as_secs()
                        ))
                    }
                    _ => return Err(anyhow!(died)),
                }
            }
        }
        let woke = watch.events().wait(None)?;
        if woke.iter().any(|&t| t != wait::STOP && t >= nodes.len()) {
            watch.on_events();
        }
    }
}

/// The flag that Ctrl-C (SIGINT) and SIGTERM set; they also wake every
/// wait of [`perpetua_ros::wait`].
pub(crate) fn stop_flag() -> anyhow::Result<&'static AtomicBool> {
    wait::stop_on_signals()
}

/// The world file as an absolute path for the nodes.
pub(crate) fn world_file_arg(config: &ConfigArgs) -> anyhow::Result<String> {
    Ok(match &config.world {
        Some(p) => std::fs::canonicalize(p)
            .with_context(|| format!("world file {}", p.display()))?
            .display()
            .to_string(),
        None => String::new(),
    })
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
    let pacing = if args.lockstep { Pacing::Lockstep } else { Pacing::RealTime(args.rtf) };
    let checkpoints = CheckpointDir::new("launch")?;
    let episode = Episode {
        config: &config,
        world_file: world_file_arg(&args.config)?,
        sets: [args.config.set.clone(), extra].concat(),
        algorithm,
        starts,
        pacing,
        service_mapping: args.service_mapping.clone(),
        checkpoints: Some(checkpoints.path()),
    };
    let stop = stop_flag()?;
    eprintln!(
        "perpetua launch: {} UAVs, {algorithm}, {} s {}, ROS_DOMAIN_ID={}",
        starts.len(),
        config.duration_s,
        match pacing {
            Pacing::Lockstep => "in lockstep".to_owned(),
            Pacing::RealTime(x) => format!("at real-time factor {x}"),
        },
        std::env::var("ROS_DOMAIN_ID").unwrap_or_else(|_| "0".into())
    );
    let started = Instant::now();
    let recorder = if args.no_record {
        None
    } else {
        let dir = args.record.clone().unwrap_or_else(|| crate::bags::default_bag_dir("launch"));
        eprintln!("perpetua launch: recording into {}", dir.display());
        let mut recorder = RecorderCommand { dir, uavs: starts.len(), bags: Vec::new(), ready: None };
        let mut child = recorder.spawn()?;
        if let Some(ready) = recorder.ready.take() {
            if !wait_until_ready(&mut child, ready)? {
                let _ = child.kill();
                let _ = child.wait();
                bail!("stopped by Ctrl-C");
            }
        }
        let command = Start::Recorder(recorder);
        Some(Running { name: "recorder".into(), child, command: Some(command), respawns: Vec::new() })
    };
    let mut nodes = spawn(&node_commands(&episode), None, false)?;
    eprintln!("perpetua launch: the nodes' checkpoints are in {}", checkpoints.path().display());
    // The recorder is supervised with the nodes: without --respawn its death
    // ends the launch with an error naming it, with it, it records on.
    let recording = recorder.is_some();
    nodes.extend(recorder);
    let outcome =
        supervise(&mut nodes, stop, args.respawn, &mut Events::new().context("watching the nodes")?);
    let recorder = if recording { nodes.pop() } else { None };
    stop_all(&mut nodes);
    // The recorder last, so that it has the nodes' last messages (it takes
    // what is still on its way before it finishes the bag).
    if let Some(r) = recorder {
        let mut r = [r];
        stop_all(&mut r);
        if let Some(Start::Recorder(command)) = &r[0].command {
            if command.bags.len() > 1 {
                let bags: Vec<String> = command.bags.iter().map(|b| b.display().to_string()).collect();
                eprintln!(
                    "perpetua launch: the recorder was started again; the episode is in {} bags: {}",
                    bags.len(),
                    bags.join(", ")
                );
            }
        }
    }
    match outcome? {
        true => eprintln!(
            "perpetua launch: episode complete after {:.1} s of wall time",
            started.elapsed().as_secs_f64()
        ),
        false => eprintln!("perpetua launch: stopped by Ctrl-C"),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::CheckpointDir;

    #[test]
    fn checkpoints_live_in_memory_backed_storage_and_go_with_their_run() {
        let dir = CheckpointDir::new("unit").unwrap();
        let path = dir.path().to_owned();
        assert!(std::fs::read_dir(&path).unwrap().next().is_none(), "{} is not empty", path.display());
        let shm = std::path::Path::new("/dev/shm");
        if std::env::var_os("XDG_RUNTIME_DIR").is_none() && shm.is_dir() {
            // Where /dev/shm takes a directory, the checkpoints go there.
            let probe = shm.join(format!("perpetua-probe-{}", std::process::id()));
            if std::fs::create_dir(&probe).is_ok() {
                std::fs::remove_dir(&probe).unwrap();
                assert!(path.starts_with(shm), "{}", path.display());
            }
        }
        drop(dir);
        assert!(!path.exists(), "{} is left", path.display());
    }

    #[test]
    fn a_killed_runs_checkpoints_are_removed_by_the_next_run() {
        let root = std::env::temp_dir().join(format!("perpetua-stale-test-{}", std::process::id()));
        std::fs::create_dir_all(&root).unwrap();
        // A pid that is not running: above the kernel's largest (2^22).
        let gone = root.join("perpetua-launch-4194999-0");
        let alive = root.join(format!("perpetua-launch-{}-7", std::process::id()));
        let other = root.join("perpetua-params-4194999-0");
        for d in [&gone, &alive, &other] {
            std::fs::create_dir_all(d).unwrap();
            std::fs::write(d.join("physics.json"), "{}").unwrap();
        }
        super::remove_stale_checkpoint_dirs(&root);
        assert!(!gone.exists(), "a dead launch's checkpoints are removed");
        assert!(alive.exists() && other.exists(), "a live process's, and other names, are left");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
