//! A ROS 2 node as ROS 2 users expect it: name and namespace (with
//! `__node`/`__ns`), typed parameters declared at start from defaults,
//! `--params-file` and `-p` (unknown or ill-typed ones refused by name),
//! settable through the parameter services with the same checks,
//! remapping, ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE, logging to
//! /rosout and stderr, and the spinner running on a thread of its own.
//! The node programs are tokio tasks: `block_on` runs one, `stop_requests`
//! (SIGINT, SIGTERM or a stopped spinner) and `parameter_sets` are events
//! they wait on beside their topics.

use std::collections::BTreeMap;
use std::net::Ipv4Addr;
use std::sync::Arc;

use anyhow::{anyhow, bail, Context as _};
use futures::{Stream, StreamExt as _};
use perpetua_msgs::ros2::message_type_name;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::log::LogLevel;
use ros2_client::{Context, Name, Node, NodeName, NodeOptions, ParameterValue};

use crate::ros_args::{self, RosArgs};

/// The values a parameter takes beyond its type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Allowed {
    /// Any value of its type.
    Any,
    /// A finite number, at least this.
    AtLeast(f64),
    /// A finite number, more than this.
    Above(f64),
    /// An integer from the first to the second, both included.
    Integers(i64, i64),
    /// One of these words.
    Words(&'static [&'static str]),
}

/// A parameter a node declares.
#[derive(Debug, Clone)]
pub struct ParamSpec {
    /// Its name.
    pub name: &'static str,
    /// Its default, which fixes its type.
    pub default: ParameterValue,
    /// What it is for.
    pub description: &'static str,
    /// What values it takes.
    pub allowed: Allowed,
    /// Whether a set at run time takes effect (otherwise it is read only
    /// at start, and refused at run time).
    pub writable: bool,
}

impl ParamSpec {
    /// A parameter read at start, any value of its type.
    pub fn new(name: &'static str, default: ParameterValue, description: &'static str) -> Self {
        Self { name, default, description, allowed: Allowed::Any, writable: false }
    }

    /// The values it takes.
    pub fn allowed(mut self, allowed: Allowed) -> Self {
        self.allowed = allowed;
        self
    }

    /// A set at run time takes effect.
    pub fn writable(mut self) -> Self {
        self.writable = true;
        self
    }

    /// What is allowed, in words.
    fn allowed_words(&self) -> String {
        match self.allowed {
            Allowed::Any => String::new(),
            Allowed::AtLeast(lo) => format!("a finite number, at least {lo}"),
            Allowed::Above(lo) => format!("a finite number, more than {lo}"),
            Allowed::Integers(lo, hi) => format!("an integer from {lo} to {hi}"),
            Allowed::Words(words) => format!("one of {}", words.join(", ")),
        }
    }

    /// Checks a value of its type against what it allows: the same check
    /// at start and at run time.
    pub fn check(&self, value: &ParameterValue) -> Result<(), String> {
        let ok = match (self.allowed, value) {
            (Allowed::Any, _) => true,
            (Allowed::AtLeast(lo), ParameterValue::Double(v)) => v.is_finite() && *v >= lo,
            (Allowed::Above(lo), ParameterValue::Double(v)) => v.is_finite() && *v > lo,
            (Allowed::Integers(lo, hi), ParameterValue::Integer(v)) => (lo..=hi).contains(v),
            (Allowed::Words(words), ParameterValue::String(v)) => words.contains(&v.as_str()),
            _ => false,
        };
        if ok {
            Ok(())
        } else {
            Err(format!("parameter '{}' is {}; allowed: {}", self.name, show(value), self.allowed_words()))
        }
    }

    /// Its ROS 2 descriptor (what `ros2 param describe` shows).
    pub fn descriptor(&self) -> ros2_client::parameters::ParameterDescriptor {
        use ros2_client::parameters::{NumericRange, ParameterDescriptor};
        let range = match self.allowed {
            Allowed::AtLeast(lo) | Allowed::Above(lo) => {
                NumericRange::FloatingPointRange { from_value: lo, to_value: f64::MAX, step: 0.0 }
            }
            Allowed::Integers(lo, hi) => NumericRange::IntegerRange { from_value: lo, to_value: hi, step: 1 },
            Allowed::Any | Allowed::Words(_) => NumericRange::NotSpecified,
        };
        let mut constraints = self.allowed_words();
        if !self.writable {
            constraints = [constraints, "read at start only".to_owned()]
                .into_iter()
                .filter(|c| !c.is_empty())
                .collect::<Vec<_>>()
                .join("; ");
        }
        ParameterDescriptor {
            name: self.name.to_owned(),
            param_type: self.default.to_parameter_type(),
            description: self.description.to_owned(),
            additional_constraints: constraints,
            read_only: !self.writable,
            dynamic_typing: false,
            range,
        }
    }
}

/// What `ros2 param describe` shows of rcl's `use_sim_time`, which every
/// node has.
fn use_sim_time_descriptor() -> ros2_client::parameters::ParameterDescriptor {
    use ros2_client::parameters::{NumericRange, ParameterDescriptor, ParameterType};
    ParameterDescriptor {
        name: "use_sim_time".to_owned(),
        param_type: ParameterType::Bool,
        description: "Whether the node's ROS time (its log stamps) follows /clock, as in rcl. The \
                      episode's simulated time does not depend on it: it comes in the stamps of what \
                      the physics publishes"
            .to_owned(),
        additional_constraints: "true or false; a --ros-args value is ignored".to_owned(),
        read_only: false,
        dynamic_typing: false,
        range: NumericRange::NotSpecified,
    }
}

/// A value as a user wrote it.
fn show(value: &ParameterValue) -> String {
    match value {
        ParameterValue::String(s) => format!("'{s}'"),
        ParameterValue::Double(v) => format!("{v}"),
        ParameterValue::Integer(v) => format!("{v}"),
        other => format!("{other:?}"),
    }
}

/// The type of a value, as ROS 2 names it.
pub fn type_name(v: &ParameterValue) -> &'static str {
    match v {
        ParameterValue::NotSet => "not set",
        ParameterValue::Boolean(_) => "bool",
        ParameterValue::Integer(_) => "integer",
        ParameterValue::Double(_) => "double",
        ParameterValue::String(_) => "string",
        ParameterValue::ByteArray(_) => "byte_array",
        ParameterValue::BooleanArray(_) => "bool_array",
        ParameterValue::IntegerArray(_) => "integer_array",
        ParameterValue::DoubleArray(_) => "double_array",
        ParameterValue::StringArray(_) => "string_array",
    }
}

/// `value` as the declared type of `declared`, if it is that type (an
/// integer is accepted for a double, an empty array for any array).
pub fn coerce(declared: &ParameterValue, value: &ParameterValue) -> Option<ParameterValue> {
    use ParameterValue as P;
    match (declared, value) {
        (P::Double(_), P::Integer(i)) => Some(P::Double(*i as f64)),
        (P::DoubleArray(_), P::IntegerArray(a)) => {
            Some(P::DoubleArray(a.iter().map(|&i| i as f64).collect()))
        }
        (P::IntegerArray(_), P::DoubleArray(a)) if a.is_empty() => Some(P::IntegerArray(vec![])),
        (P::StringArray(_), P::DoubleArray(a)) if a.is_empty() => Some(P::StringArray(vec![])),
        (P::BooleanArray(_), P::DoubleArray(a)) if a.is_empty() => Some(P::BooleanArray(vec![])),
        (d, v) if std::mem::discriminant(d) == std::mem::discriminant(v) => Some(v.clone()),
        _ => None,
    }
}

/// How far DDS discovery reaches (ROS_AUTOMATIC_DISCOVERY_RANGE).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// This host only, over loopback (perpetua's default).
    Localhost,
    /// Every interface.
    Subnet,
}

impl DiscoveryRange {
    /// From the environment; LOCALHOST when unset.
    pub fn from_env() -> anyhow::Result<Self> {
        match std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE").as_deref() {
            Err(_) | Ok("") | Ok("LOCALHOST") | Ok("SYSTEM_DEFAULT") => Ok(Self::Localhost),
            Ok("SUBNET") => Ok(Self::Subnet),
            Ok("OFF") => bail!("ROS_AUTOMATIC_DISCOVERY_RANGE=OFF is not supported; use LOCALHOST or SUBNET"),
            Ok(other) => bail!("ROS_AUTOMATIC_DISCOVERY_RANGE={other} is not one of LOCALHOST, SUBNET, OFF"),
        }
    }
}

/// ROS_DOMAIN_ID, 0 when unset.
pub fn domain_id_from_env() -> anyhow::Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(s) if s.trim().is_empty() => Ok(0),
        Ok(s) => {
            let id: u16 =
                s.trim().parse().map_err(|_| anyhow!("ROS_DOMAIN_ID={s} is not a number from 0 to 232"))?;
            if id > 232 {
                bail!("ROS_DOMAIN_ID={id} is out of range; ROS 2 allows 0 to 232");
            }
            Ok(id)
        }
    }
}

/// How often a node announces itself on discovery (SPDP); its lease is
/// five times this.
pub const SPDP_PERIOD: std::time::Duration = std::time::Duration::from_millis(1500);

/// The largest message a node takes in fragments, serialized. The graph's
/// largest (a marker array, a parameter list) are a few kilobytes; a
/// DATA_FRAG's sample size is the sender's word and sizes the buffer that
/// reassembles it, so a node keeps at most four of these in reassembly.
pub const MAX_SAMPLE_SIZE: usize = 4 << 20;

/// Makes a panic on any thread end the process, status 101, after the
/// panic's message. RustDDS runs each participant's event loop and
/// discovery on threads of their own: a panic there ended only that
/// thread, and the node lived on without DDS, which a respawning launch
/// cannot tell from a node at work.
pub fn exit_on_panic() {
    let report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        report(info);
        let thread = std::thread::current();
        eprintln!(
            "perpetua: the panic on thread '{}' ends the process",
            thread.name().unwrap_or("<unnamed>")
        );
        std::process::exit(101);
    }));
}

/// A DDS context on the environment's domain, bound to loopback unless
/// the discovery range is SUBNET.
pub fn context() -> anyhow::Result<Context> {
    let domain = domain_id_from_env()?;
    // A node that dies without a word (SIGKILL) holds back its peers'
    // reliable writers to its readers until its lease runs out: announced
    // every 1.5 s, with a lease of 7.5 s, where RustDDS's own would be 50 s
    // (Fast DDS's 20 s). Longer than a pause of a few seconds (SIGSTOP, a
    // loaded machine): a participant dropped by its peers and found again
    // does not get its service requests through in RustDDS 0.15 (issue 12).
    let builder =
        DomainParticipantBuilder::new(domain).spdp_period(SPDP_PERIOD).max_sample_size(MAX_SAMPLE_SIZE);
    let builder = match DiscoveryRange::from_env()? {
        DiscoveryRange::Localhost => builder.with_only_networks([Ipv4Addr::LOCALHOST]),
        DiscoveryRange::Subnet => builder,
    };
    let dp = builder.build().context("creating the DDS participant")?;
    let context = Context::from_domain_participant(dp).context("creating the ROS 2 context")?;
    // Every endpoint announces its type's RIHS01 hash, as rmw does: `ros2
    // topic info -v` shows it, and a Jazzy peer can check the types match.
    context.set_type_hashes(perpetua_msgs::type_hash);
    Ok(context)
}

/// Resolves relative names into the node's namespace and applies remaps.
#[derive(Debug, Clone)]
pub struct Names {
    namespace: String,
    remaps: Vec<(String, String)>,
}

impl Names {
    /// Names in `namespace` with `remaps` (from -> to).
    pub fn new(namespace: &str, remaps: &[(String, String)]) -> Self {
        let namespace =
            if namespace.starts_with('/') { namespace.to_owned() } else { format!("/{namespace}") };
        let mut n = Self { namespace, remaps: Vec::new() };
        n.remaps = remaps.iter().map(|(a, b)| (n.absolute(a), n.absolute(b))).collect();
        n
    }

    fn absolute(&self, name: &str) -> String {
        if name.starts_with('/') {
            name.to_owned()
        } else if self.namespace == "/" {
            format!("/{name}")
        } else {
            format!("{}/{name}", self.namespace)
        }
    }

    /// The fully qualified name after remapping.
    pub fn resolve(&self, name: &str) -> String {
        let full = self.absolute(name);
        self.remaps.iter().find(|(from, _)| *from == full).map_or(full, |(_, to)| to.clone())
    }

    /// As a ros2-client name.
    pub fn name(&self, name: &str) -> anyhow::Result<Name> {
        let full = self.resolve(name);
        Name::parse(&full).map_err(|e| anyhow!("'{full}' is not a valid ROS 2 name: {e:?}"))
    }

    /// The namespace.
    pub fn namespace(&self) -> &str {
        &self.namespace
    }
}

/// A started node: the ros2-client node, its names and its parameters.
pub struct RosNode {
    /// The ros2-client node (its spinner runs on a thread of its own).
    pub node: Node,
    /// Name resolution.
    pub names: Names,
    /// The node's fully qualified name.
    pub fqn: String,
    declared: Arc<BTreeMap<String, ParameterValue>>,
    spinner_stopped: Option<tokio::sync::oneshot::Receiver<String>>,
    signalled: Option<tokio::sync::watch::Receiver<bool>>,
    parameter_sets: Option<tokio::sync::mpsc::UnboundedReceiver<(String, ParameterValue)>>,
    /// Writes the decision-step stamps, if kept, as the node leaves.
    _hop_trace: HopTraceOnDrop,
    /// Last, so that it drops after `node`, whose drop stops the spinner.
    _spinner: SpinnerThread,
}

/// The spinner's thread, joined when the node drops: the spinner holds the
/// DDS participant too, and only when the last holder lets go does the
/// participant tell its peers that it and its endpoints are gone (otherwise
/// they notice only when its lease runs out).
struct SpinnerThread(Option<std::thread::JoinHandle<()>>);

impl Drop for SpinnerThread {
    fn drop(&mut self) {
        if let Some(thread) = self.0.take() {
            let _ = thread.join();
        }
    }
}

/// Writes this process's decision-step stamps when dropped
/// ([`crate::hop_trace`]; nothing unless they are kept).
struct HopTraceOnDrop;

impl Drop for HopTraceOnDrop {
    fn drop(&mut self) {
        crate::hop_trace::write_out();
    }
}

/// Why a node program stops before its work is done.
#[derive(Debug)]
pub enum Stop {
    /// SIGINT or SIGTERM: leave the graph cleanly.
    Signal,
    /// The ROS 2 spinner stopped: an error that ends the node.
    Spinner(anyhow::Error),
}

impl Stop {
    /// The node program's result: a signal ends it cleanly (said on
    /// /rosout), a stopped spinner with its error.
    pub fn end(self, ros: &RosNode) -> anyhow::Result<()> {
        match self {
            Stop::Signal => {
                ros.log(LogLevel::Info, "SIGINT or SIGTERM: leaving the graph");
                Ok(())
            }
            Stop::Spinner(e) => Err(e),
        }
    }
}

/// Runs a node program's future on a tokio runtime of one thread (the
/// spinner and RustDDS have threads of their own).
pub fn block_on<F: std::future::Future>(future: F) -> anyhow::Result<F::Output> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .enable_io()
        .build()
        .context("starting the tokio runtime")?;
    Ok(runtime.block_on(future))
}

/// Several streams as one, each item with the index of its stream (a UAV's
/// id for per-UAV topics and actions).
pub fn indexed<'a, S>(
    streams: impl IntoIterator<Item = S>,
) -> impl Stream<Item = (usize, S::Item)> + Unpin + 'a
where
    S: Stream + 'a,
{
    futures::stream::select_all(
        streams.into_iter().enumerate().map(|(i, s)| s.map(move |item| (i, item)).boxed_local()),
    )
}

/// The samples of several subscriptions as one stream, each with the index
/// of its subscription.
pub fn indexed_samples<'a, M: serde::de::DeserializeOwned + 'static>(
    subs: &'a [ros2_client::Subscription<M>],
) -> impl Stream<Item = (usize, ros2_client::ReadResult<(M, ros2_client::MessageInfo)>)> + Unpin + 'a {
    indexed(subs.iter().map(|s| s.async_stream()))
}

/// The samples of a subscription that may not exist: none, for ever, when
/// it does not.
pub fn optional_samples<'a, M: serde::de::DeserializeOwned + 'static>(
    sub: Option<&'a ros2_client::Subscription<M>>,
) -> futures::stream::LocalBoxStream<'a, ros2_client::ReadResult<(M, ros2_client::MessageInfo)>> {
    match sub {
        Some(sub) => sub.async_stream().boxed_local(),
        None => futures::stream::pending().boxed_local(),
    }
}

/// Resolves at `at`: at once if it has passed (without a trip through the
/// timer), never if there is none. For a `select!` branch on a protocol's
/// `poll_timeout` or another optional deadline.
pub async fn deadline(at: Option<tokio::time::Instant>) {
    match at {
        None => std::future::pending().await,
        Some(at) if at <= tokio::time::Instant::now() => {}
        Some(at) => tokio::time::sleep_until(at).await,
    }
}

/// A deadline timer to the microsecond, for the physics' pacing: tokio's
/// timer rounds every sleep up to its next millisecond, which at a
/// real-time factor of 100 is five 20 ms ticks, published in bursts of five
/// with a millisecond's silence between. A Linux timerfd on tokio's reactor
/// (no thread, no spinning) fires when asked.
pub struct PreciseTimer {
    fd: tokio::io::unix::AsyncFd<TimerFd>,
}

/// nix's timerfd with the raw descriptor tokio's `AsyncFd` asks for.
struct TimerFd(nix::sys::timerfd::TimerFd);

impl std::os::fd::AsRawFd for TimerFd {
    fn as_raw_fd(&self) -> std::os::fd::RawFd {
        use std::os::fd::AsFd as _;
        self.0.as_fd().as_raw_fd()
    }
}

impl PreciseTimer {
    /// A disarmed timer; on a runtime of [`block_on`]'s.
    pub fn new() -> anyhow::Result<Self> {
        use nix::sys::timerfd::{ClockId, TimerFlags};
        let fd = nix::sys::timerfd::TimerFd::new(
            ClockId::CLOCK_MONOTONIC,
            TimerFlags::TFD_NONBLOCK | TimerFlags::TFD_CLOEXEC,
        )
        .context("creating a timerfd")?;
        // SAFETY: the descriptor is the timerfd's own (an OwnedFd), open
        // until the AsyncFd that owns it drops it, and always the same one.
        let fd = unsafe {
            tokio::io::unix::AsyncFd::register_with_interest(TimerFd(fd), tokio::io::Interest::READABLE)
        }
        .map_err(|e| anyhow!("registering a timerfd with tokio: {}", e.into_parts().1))?;
        Ok(Self { fd })
    }

    /// Resolves at `at`, as [`deadline`] does. Arming replaces any earlier
    /// deadline (a `select!` that took another branch dropped its wait).
    pub async fn until(&mut self, at: Option<tokio::time::Instant>) {
        use nix::sys::time::TimeSpec;
        use nix::sys::timerfd::{Expiration, TimerSetTimeFlags};
        let Some(at) = at else { return std::future::pending().await };
        loop {
            let now = tokio::time::Instant::now();
            if at <= now {
                return;
            }
            let wait = TimeSpec::from_duration(at - now);
            // Setting fails only for an invalid time, and reading readiness
            // only when the reactor is gone: then tokio's millisecond timer
            // keeps the pace.
            if self.fd.get_ref().0.set(Expiration::OneShot(wait), TimerSetTimeFlags::empty()).is_err() {
                return tokio::time::sleep_until(at).await;
            }
            let Ok(mut ready) = self.fd.readable().await else { return tokio::time::sleep_until(at).await };
            // Reading takes the expiry; a stale readiness (from a deadline
            // replaced before it fired) reads nothing and waits again.
            let _ = ready.try_io(|fd| fd.get_ref().0.wait().map_err(std::io::Error::from));
        }
    }
}

impl RosNode {
    /// Starts a node named `default_name` (unless `__node` says otherwise)
    /// declaring `params`, from the program's arguments.
    pub fn start(default_name: &str, params: &[ParamSpec], args: Vec<String>) -> anyhow::Result<Self> {
        let args: RosArgs = ros_args::parse(args).map_err(|e| anyhow!(e))?;
        if let Some(unexpected) = args.other.first() {
            bail!("unexpected argument '{unexpected}'; node options go after --ros-args (e.g. --ros-args -p name:=value)");
        }
        let name = args.node_name.clone().unwrap_or_else(|| default_name.to_owned());
        let names = Names::new(args.namespace.as_deref().unwrap_or("/"), &args.remaps);
        let fqn = if names.namespace() == "/" {
            format!("/{name}")
        } else {
            format!("{}/{name}", names.namespace())
        };

        let mut values: BTreeMap<String, ParameterValue> =
            params.iter().map(|p| (p.name.to_owned(), p.default.clone())).collect();
        let mut overrides = Vec::new();
        for f in &args.params_files {
            overrides.extend(ros_args::params_file(f, &fqn).map_err(|e| anyhow!(e))?);
        }
        overrides.extend(args.params.iter().cloned());
        for (k, v) in overrides {
            if k == "use_sim_time" {
                // rcl's, not the node's: launch files pass it to every node.
                // The episode's time is in the physics' stamps either way.
                continue;
            }
            let Some(declared) = values.get(&k) else {
                let known: Vec<&str> = params.iter().map(|p| p.name).collect();
                bail!("unknown parameter '{k}' for node {fqn}; declared: {}", known.join(", "));
            };
            let v = coerce(declared, &v).ok_or_else(|| {
                anyhow!(
                    "parameter '{k}' is of type {}, not {} (given {v:?})",
                    type_name(declared),
                    type_name(&v)
                )
            })?;
            values.insert(k, v);
        }
        for spec in params {
            spec.check(&values[spec.name]).map_err(|e| anyhow!(e))?;
        }
        let declared = Arc::new(values);
        let mut options = NodeOptions::new().enable_rosout(true);
        for (k, v) in declared.iter() {
            options = options.declare_parameter(k, v.clone());
        }
        let (set_tx, set_rx) = tokio::sync::mpsc::unbounded_channel();
        options = options.parameter_set_action(Box::new(move |name: &str, value: &ParameterValue| {
            // The node program may be gone already; nothing to tell then.
            let _ = set_tx.send((name.to_owned(), value.clone()));
            Ok(())
        }));
        // A set at run time is checked as the start value was (one read
        // only at start is refused by its descriptor, given below).
        let specs: Vec<ParamSpec> = params.to_vec();
        options = options.parameter_validator(Box::new(move |name: &str, value: &ParameterValue| {
            let Some(spec) = specs.iter().find(|p| p.name == name) else {
                return Err(format!("parameter '{name}' is not declared"));
            };
            let Some(value) = coerce(&spec.default, value) else {
                return Err(format!(
                    "parameter '{name}' is of type {}, not {}",
                    type_name(&spec.default),
                    type_name(value)
                ));
            };
            spec.check(&value)
        }));
        let node_name =
            NodeName::new(names.namespace(), &name).map_err(|e| anyhow!("bad node name '{name}': {e:?}"))?;
        let mut node = context()?.new_node(node_name, options).context("creating the node")?;
        for spec in params {
            node.set_parameter_descriptor(spec.descriptor());
        }
        node.set_parameter_descriptor(use_sim_time_descriptor());
        let spinner = node.spinner().context("starting the spinner")?;
        let (stopped_tx, stopped_rx) = tokio::sync::oneshot::channel();
        let spinner = std::thread::Builder::new()
            .name("ros2-spinner".into())
            .spawn(move || {
                let why = match smol::block_on(spinner.spin()) {
                    Ok(()) => "it returned".to_owned(),
                    Err(e) => format!("{e:?}"),
                };
                let _ = stopped_tx.send(why);
            })
            .context("spawning the spinner thread")?;
        // SIGINT and SIGTERM end the node cleanly: it leaves the graph, so
        // that its peers see it go at once. The handler replaces an
        // inherited "ignore" too (a node started in the background by a
        // script ignores SIGINT).
        let (signal_tx, signal_rx) = tokio::sync::watch::channel(false);
        if let Err(e) = ctrlc::set_handler(move || {
            let _ = signal_tx.send(true);
        }) {
            eprintln!("[Warn] [{fqn}]: no SIGINT and SIGTERM handling: {e}");
        }
        Ok(Self {
            node,
            names,
            fqn,
            declared,
            spinner_stopped: Some(stopped_rx),
            signalled: Some(signal_rx),
            parameter_sets: Some(set_rx),
            _hop_trace: HopTraceOnDrop,
            _spinner: SpinnerThread(Some(spinner)),
        })
    }

    /// Resolves when the node program must stop before its work is done:
    /// on SIGINT or SIGTERM, or when the spinner has stopped (the node then
    /// serves no parameters, graph events or sim time). Taken once, by the
    /// node program's event loop.
    pub fn stop_requests(&mut self) -> impl std::future::Future<Output = Stop> + Unpin {
        let spinner = self.spinner_stopped.take().expect("stop_requests is taken once");
        let mut signalled = self.signalled.take().expect("stop_requests is taken once");
        Box::pin(async move {
            tokio::select! {
                why = spinner => {
                    let why = why.unwrap_or_else(|_| "its thread ended".to_owned());
                    Stop::Spinner(anyhow!("the ROS 2 spinner stopped: {why}"))
                }
                // A closed channel (no handler) never stops the node.
                Ok(_) = signalled.wait_for(|s| *s) => Stop::Signal,
            }
        })
    }

    /// Every parameter set (name and value, at start and through the
    /// parameter services, after its checks passed), in order. Taken once.
    pub fn parameter_sets(&mut self) -> tokio::sync::mpsc::UnboundedReceiver<(String, ParameterValue)> {
        self.parameter_sets.take().expect("parameter_sets is taken once")
    }

    /// Every parameter's value at start.
    pub fn start_values(&self) -> &BTreeMap<String, ParameterValue> {
        &self.declared
    }

    /// A parameter's current value (as set at start or through the
    /// parameter services), in its declared type.
    pub fn param(&self, name: &str) -> ParameterValue {
        let declared = self.declared.get(name).unwrap_or_else(|| panic!("parameter {name} is declared"));
        self.node.get_parameter(name).and_then(|v| coerce(declared, &v)).unwrap_or_else(|| declared.clone())
    }

    /// A double parameter.
    pub fn f64(&self, name: &str) -> f64 {
        match self.param(name) {
            ParameterValue::Double(d) => d,
            other => panic!("{name} is {other:?}"),
        }
    }

    /// An integer parameter.
    pub fn i64(&self, name: &str) -> i64 {
        match self.param(name) {
            ParameterValue::Integer(i) => i,
            other => panic!("{name} is {other:?}"),
        }
    }

    /// A string parameter.
    pub fn string(&self, name: &str) -> String {
        match self.param(name) {
            ParameterValue::String(s) => s,
            other => panic!("{name} is {other:?}"),
        }
    }

    /// A string-array parameter.
    pub fn strings(&self, name: &str) -> Vec<String> {
        match self.param(name) {
            ParameterValue::StringArray(s) => s,
            other => panic!("{name} is {other:?}"),
        }
    }

    /// A double-array parameter.
    pub fn f64s(&self, name: &str) -> Vec<f64> {
        match self.param(name) {
            ParameterValue::DoubleArray(s) => s,
            other => panic!("{name} is {other:?}"),
        }
    }

    /// An integer-array parameter.
    pub fn i64s(&self, name: &str) -> Vec<i64> {
        match self.param(name) {
            ParameterValue::IntegerArray(s) => s,
            other => panic!("{name} is {other:?}"),
        }
    }

    /// A publisher of `M` on `name` (resolved in the node's namespace,
    /// remaps applied); the topic's `qos` is the writer's.
    pub fn publisher<M: perpetua_msgs::RosMessage + serde::Serialize>(
        &mut self,
        name: &str,
        qos: &ros2_client::QosProfile,
    ) -> anyhow::Result<ros2_client::Publisher<M>> {
        let topic = self.node.create_topic(&self.names.name(name)?, message_type_name::<M>(), qos)?;
        Ok(self.node.create_publisher::<M>(&topic, None)?)
    }

    /// A subscription to `M` on `name`, as `publisher` names it.
    pub fn subscription<M: perpetua_msgs::RosMessage + 'static>(
        &mut self,
        name: &str,
        qos: &ros2_client::QosProfile,
    ) -> anyhow::Result<ros2_client::Subscription<M>> {
        let topic = self.node.create_topic(&self.names.name(name)?, message_type_name::<M>(), qos)?;
        Ok(self.node.create_subscription::<M>(&topic, None)?)
    }

    /// Hands a received sample to `accept`, which says why a sample is
    /// unusable (`Err`); an unusable or undecodable sample is dropped with a
    /// warning about `what` (formatted only then), and the node keeps
    /// running.
    pub fn accept_sample<M>(
        &self,
        sample: ros2_client::ReadResult<(M, ros2_client::MessageInfo)>,
        what: std::fmt::Arguments<'_>,
        accept: impl FnOnce(M) -> Result<(), String>,
    ) {
        match sample {
            Ok((m, _)) => {
                if let Err(why) = accept(m) {
                    self.log_dropped(what, why);
                }
            }
            Err(e) => self.log_dropped(what, format!("{e:?}")),
        }
    }

    /// Warns that a malformed `what` was dropped, and why.
    pub fn log_dropped(&self, what: impl std::fmt::Display, why: impl std::fmt::Display) {
        self.log(LogLevel::Warn, &format!("dropped a malformed {what}: {why}"));
    }

    /// Takes every sample already waiting on `sub` (without waiting) and
    /// hands each to `accept` as `accept_sample` does.
    pub fn take_waiting<M: serde::de::DeserializeOwned + 'static>(
        &self,
        sub: &ros2_client::Subscription<M>,
        what: std::fmt::Arguments<'_>,
        mut accept: impl FnMut(M) -> Result<(), String>,
    ) {
        loop {
            match sub.take() {
                Ok(Some(sample)) => self.accept_sample(Ok(sample), what, &mut accept),
                Ok(None) => return,
                Err(e) => return self.accept_sample::<M>(Err(e), what, |_| Ok(())),
            }
        }
    }

    /// Awaits `matched`, a wait for matched endpoints at start-up, saying on
    /// /rosout every 5 s what it still waits for; ends with an error if the
    /// spinner stops meanwhile.
    pub async fn wait_matched<T>(
        &self,
        what: &str,
        matched: impl std::future::Future<Output = T>,
        stop: &mut (impl std::future::Future<Output = Stop> + Unpin),
    ) -> Result<T, Stop> {
        tokio::pin!(matched);
        let started = std::time::Instant::now();
        loop {
            tokio::select! {
                done = &mut matched => return Ok(done),
                stop = &mut *stop => return Err(stop),
                _ = tokio::time::sleep(std::time::Duration::from_secs(5)) => self.log(
                    LogLevel::Warn,
                    &format!("still waiting for {what} after {:.0} s", started.elapsed().as_secs_f64()),
                ),
            }
        }
    }

    /// Logs a protocol's message at its severity.
    pub fn log_severity(&self, severity: perpetua_world::Severity, message: &str) {
        let level = match severity {
            perpetua_world::Severity::Info => LogLevel::Info,
            perpetua_world::Severity::Warn => LogLevel::Warn,
        };
        self.log(level, message);
    }

    /// Logs to /rosout and to stderr.
    pub fn log(&self, level: LogLevel, message: &str) {
        ros2_client::rosout!(self.node, level, "{}", message);
        eprintln!("[{level:?}] [{}]: {message}", self.fqn);
    }
}

#[cfg(test)]
mod tests {
    /// Set in the child this test starts: the child is the process whose
    /// thread panics.
    const CHILD: &str = "PERPETUA_EXIT_ON_PANIC_CHILD";

    #[test]
    fn a_panic_on_any_thread_ends_the_process_with_status_101() {
        if std::env::var_os(CHILD).is_some() {
            super::exit_on_panic();
            let _ = std::thread::Builder::new()
                .name("RustDDS Participant 0 event loop".into())
                .spawn(|| panic!("as a DDS thread might"))
                .unwrap()
                .join();
            // Not reached: the hook ended the process. A live process
            // without the thread would say so.
            std::process::exit(0);
        }
        let exe = std::env::current_exe().unwrap();
        let out = std::process::Command::new(exe)
            .args([
                "--exact",
                "--nocapture",
                "runtime::tests::a_panic_on_any_thread_ends_the_process_with_status_101",
            ])
            .env(CHILD, "1")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(101), "{stderr}");
        assert!(
            stderr.contains("the panic on thread 'RustDDS Participant 0 event loop' ends the process"),
            "{stderr}"
        );
    }
}
