//! The configuration: the embedded defaults (`launch_scripts/worlds/thesis.toml`),
//! a world file over them, `--set key=value` over both, then checks that
//! name the offending key and say what is allowed.

use std::fmt;
use std::path::Path;

use perpetua_agent::{AgentParams, Algorithm};
use perpetua_physics::PhysicsParams;
use perpetua_world::{Cell, MoveParams, StateSpace, WorldConfig};
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

/// The embedded defaults: the thesis's world and experiment.
pub const DEFAULT_CONFIG_TOML: &str = include_str!("../../../launch_scripts/worlds/thesis.toml");

/// Everything a run needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The experiment seed.
    pub seed: u64,
    /// Episode length, simulated seconds.
    pub duration_s: f64,
    /// The laws of the environment.
    pub world: WorldConfig,
    /// The physics and the move judgement.
    pub physics: PhysicsParams,
    /// The learning constants.
    pub agent: AgentParams,
    /// What the experiment runs.
    pub experiment: ExperimentConfig,
}

/// What the experiment runs (docs/experiment.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// UAVs per episode.
    pub uavs: usize,
    /// Algorithms, each over every start set.
    pub algorithms: Vec<Algorithm>,
    /// Start way-points, metres; ordered tuples of distinct ones make the
    /// start sets unless `start_sets` is given.
    pub start_points: Vec<[f64; 3]>,
    /// Explicit start sets, one way-point per UAV each.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_sets: Option<Vec<Vec<[f64; 3]>>>,
    /// Metrics sampling period, simulated seconds.
    pub sample_period_s: f64,
}

/// Most start sets the ordered tuples of `start_points` may make before
/// `start_sets` must be given explicitly.
pub const MAX_GENERATED_START_SETS: usize = 10_000;

/// A configuration problem: the key and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// Dotted key, e.g. `world.acceptance_radius` (empty for a whole file).
    pub key: String,
    /// What is wrong and what is allowed.
    pub problem: String,
}

impl ConfigError {
    pub(crate) fn new(key: impl Into<String>, problem: impl Into<String>) -> Self {
        Self { key: key.into(), problem: problem.into() }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}", self.problem)
        } else {
            write!(f, "{}: {}", self.key, self.problem)
        }
    }
}

impl std::error::Error for ConfigError {}

impl Config {
    /// The embedded defaults.
    pub fn thesis() -> Self {
        Self::load(None, &[]).expect("the embedded defaults are valid")
    }

    /// Defaults, then the world file (if any), then `key=value` overrides;
    /// checked.
    pub fn load(world_file: Option<&Path>, overrides: &[String]) -> Result<Self, ConfigError> {
        Self::load_layers(world_file, Table::new(), overrides)
    }

    /// As [`Self::load`], with `layer` (a world file's tables, given as
    /// values, e.g. from Python keyword arguments) over the world file and
    /// under the `key=value` overrides.
    pub fn load_layers(
        world_file: Option<&Path>,
        layer: Table,
        overrides: &[String],
    ) -> Result<Self, ConfigError> {
        let mut table = parse_table(DEFAULT_CONFIG_TOML, "the embedded defaults")?;
        if let Some(path) = world_file {
            let text = std::fs::read_to_string(path).map_err(|e| {
                ConfigError::new("", format!("cannot read world file {}: {e}", path.display()))
            })?;
            let file = parse_table(&text, &format!("world file {}", path.display()))?;
            merge(&mut table, file);
        }
        merge(&mut table, layer);
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        Self::from_table(table)
    }

    /// Deserializes and checks a full configuration table.
    pub fn from_table(table: Table) -> Result<Self, ConfigError> {
        let config: Config = serde_path_to_error::deserialize(Value::Table(table)).map_err(|e| {
            let key = e.path().to_string();
            ConfigError::new(if key == "." { String::new() } else { key }, e.into_inner().to_string())
        })?;
        config.validate()?;
        Ok(config)
    }

    /// How the action server judges moves.
    pub fn move_params(&self) -> MoveParams {
        MoveParams {
            waypoint_tolerance: self.physics.waypoint_tolerance,
            move_timeout_s: self.physics.move_timeout_s,
        }
    }

    /// The start sets of the experiment, as way-points, in run order.
    pub fn start_sets(&self) -> Vec<Vec<Cell>> {
        let grid = &self.world.grid;
        let cell = |p: &[f64; 3]| grid.nearest_cell(&(*p).into());
        match &self.experiment.start_sets {
            Some(sets) => sets.iter().map(|s| s.iter().map(cell).collect()).collect(),
            None => {
                let points: Vec<Cell> = self.experiment.start_points.iter().map(cell).collect();
                ordered_tuples(&points, self.experiment.uavs)
            }
        }
    }

    /// Checks every value; the first problem found is returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("duration_s", self.duration_s, "simulated seconds")?;
        self.validate_world()?;
        self.validate_physics()?;
        self.validate_agent()?;
        self.validate_experiment()
    }

    fn validate_world(&self) -> Result<(), ConfigError> {
        let w = &self.world;
        let g = &w.grid;
        for (i, o) in g.origin.iter().enumerate() {
            finite(&format!("world.grid.origin[{i}]"), *o)?;
        }
        positive("world.grid.spacing", g.spacing, "metres")?;
        for (i, n) in g.size.iter().enumerate() {
            if *n == 0 {
                return Err(ConfigError::new(
                    format!("world.grid.size[{i}]"),
                    "must be at least 1 way-point",
                ));
            }
        }
        if g.cell_count() < 2 {
            return Err(ConfigError::new(
                "world.grid.size",
                "the grid needs at least 2 way-points, so that every way-point has a move",
            ));
        }
        positive("world.acceptance_radius", w.acceptance_radius, "metres")?;
        positive("world.relapse_time_s", w.relapse_time_s, "seconds")?;
        positive("world.recent_pop_s", w.recent_pop_s, "seconds")?;
        non_negative("world.collision_distance", w.collision_distance, "metres")?;
        for (i, b) in w.bubbles.iter().enumerate() {
            let key = format!("world.bubbles[{i}]");
            if b.name.trim().is_empty() {
                return Err(ConfigError::new(format!("{key}.name"), "must not be empty"));
            }
            if let Some(j) = w.bubbles[..i].iter().position(|o| o.name == b.name) {
                return Err(ConfigError::new(
                    format!("{key}.name"),
                    format!("duplicate name '{}' (also world.bubbles[{j}]); names must be unique", b.name),
                ));
            }
            self.on_grid(&format!("{key}.position"), &b.position)?;
            if let Some(j) = w.bubbles[..i].iter().position(|o| o.position == b.position) {
                return Err(ConfigError::new(
                    format!("{key}.position"),
                    format!(
                        "{:?} is also the place of world.bubbles[{j}]; one bubble per way-point",
                        b.position
                    ),
                ));
            }
        }
        if StateSpace::new(g, w.bubbles.len()).is_none() {
            return Err(ConfigError::new(
                "world.bubbles",
                format!(
                    "{} bubbles on {} way-points make more states than a u64 index holds; use fewer",
                    w.bubbles.len(),
                    g.cell_count()
                ),
            ));
        }
        Ok(())
    }

    fn validate_physics(&self) -> Result<(), ConfigError> {
        let p = &self.physics;
        positive("physics.dt", p.dt, "simulated seconds")?;
        non_negative("physics.kp", p.kp, "1/s")?;
        non_negative("physics.ki", p.ki, "1/s^2")?;
        positive("physics.v_max", p.v_max, "m/s")?;
        positive("physics.tau", p.tau, "seconds")?;
        if p.dt > p.tau {
            return Err(ConfigError::new(
                "physics.dt",
                format!(
                    "{} s is longer than physics.tau = {} s; the velocity response needs dt <= tau",
                    p.dt, p.tau
                ),
            ));
        }
        non_negative("physics.sigma", p.sigma, "m/s per sqrt(s)")?;
        positive("physics.waypoint_tolerance", p.waypoint_tolerance, "metres")?;
        positive("physics.move_timeout_s", p.move_timeout_s, "seconds")?;
        if self.duration_s / p.dt > 1e9 {
            return Err(ConfigError::new("duration_s", "more than 10^9 ticks of physics.dt; shorten it"));
        }
        Ok(())
    }

    fn validate_agent(&self) -> Result<(), ConfigError> {
        let a = &self.agent;
        let unit = |key: &str, v: f64| in_range(key, v, 0.0, 1.0);
        in_range("agent.alpha", a.alpha, f64::MIN_POSITIVE, 1.0)?;
        unit("agent.gamma", a.gamma)?;
        unit("agent.reward_discount", a.reward_discount)?;
        unit("agent.eps_0", a.eps_0)?;
        unit("agent.eps_min", a.eps_min)?;
        positive("agent.eps_tau_s", a.eps_tau_s, "simulated seconds")?;
        unit("agent.q_htn_eps", a.q_htn_eps)?;
        in_range("agent.q_htn_kappa", a.q_htn_kappa, a.q_htn_eps, 1.0)
            .map_err(|e| ConfigError::new(e.key, format!("{} (kappa >= agent.q_htn_eps)", e.problem)))?;
        if a.planner_horizon == 0 {
            return Err(ConfigError::new("agent.planner_horizon", "must be at least 1 move"));
        }
        Ok(())
    }

    fn validate_experiment(&self) -> Result<(), ConfigError> {
        let e = &self.experiment;
        if e.uavs == 0 {
            return Err(ConfigError::new("experiment.uavs", "must be at least 1"));
        }
        if e.algorithms.is_empty() {
            return Err(ConfigError::new(
                "experiment.algorithms",
                "must name at least one of q, q_htn, random, htn_only",
            ));
        }
        for (i, a) in e.algorithms.iter().enumerate() {
            if e.algorithms[..i].contains(a) {
                return Err(ConfigError::new(
                    format!("experiment.algorithms[{i}]"),
                    format!("'{a}' is listed twice"),
                ));
            }
        }
        positive("experiment.sample_period_s", e.sample_period_s, "simulated seconds")?;
        for (i, p) in e.start_points.iter().enumerate() {
            let key = format!("experiment.start_points[{i}]");
            self.on_grid(&key, p)?;
            if e.start_points[..i].contains(p) {
                return Err(ConfigError::new(key, format!("{p:?} is listed twice")));
            }
        }
        match &e.start_sets {
            Some(sets) => {
                if sets.is_empty() {
                    return Err(ConfigError::new(
                        "experiment.start_sets",
                        "must hold at least one start set",
                    ));
                }
                for (i, set) in sets.iter().enumerate() {
                    let key = format!("experiment.start_sets[{i}]");
                    if set.len() != e.uavs {
                        return Err(ConfigError::new(
                            key,
                            format!(
                                "has {} way-points; it needs one per UAV (experiment.uavs = {})",
                                set.len(),
                                e.uavs
                            ),
                        ));
                    }
                    for (j, p) in set.iter().enumerate() {
                        self.on_grid(&format!("{key}[{j}]"), p)?;
                        if set[..j].contains(p) {
                            return Err(ConfigError::new(
                                format!("{key}[{j}]"),
                                format!(
                                    "{p:?} is taken by an earlier UAV of the set; starts must be distinct"
                                ),
                            ));
                        }
                    }
                }
            }
            None => {
                let n = e.start_points.len();
                if n < e.uavs {
                    return Err(ConfigError::new(
                        "experiment.start_points",
                        format!(
                            "{n} points cannot start {} UAVs at distinct way-points; give more or start_sets",
                            e.uavs
                        ),
                    ));
                }
                let count = (0..e.uavs).try_fold(1usize, |acc, k| acc.checked_mul(n - k));
                if count.is_none_or(|c| c > MAX_GENERATED_START_SETS) {
                    return Err(ConfigError::new(
                        "experiment.start_points",
                        format!(
                            "{n} points for {} UAVs make more than {MAX_GENERATED_START_SETS} ordered start sets; \
                             give experiment.start_sets explicitly",
                            e.uavs
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    fn on_grid(&self, key: &str, p: &[f64; 3]) -> Result<(), ConfigError> {
        for (i, v) in p.iter().enumerate() {
            finite(&format!("{key}[{i}]"), *v)?;
        }
        let g = &self.world.grid;
        if g.cell_at(&(*p).into()).is_none() {
            return Err(ConfigError::new(
                key,
                format!("{p:?} is not a way-point of the grid; {}", g.coordinates_text()),
            ));
        }
        Ok(())
    }
}

/// Every ordered tuple of `k` distinct points, in lexicographic order of
/// their positions in `points`.
fn ordered_tuples(points: &[Cell], k: usize) -> Vec<Vec<Cell>> {
    fn extend(points: &[Cell], k: usize, prefix: &mut Vec<usize>, out: &mut Vec<Vec<Cell>>) {
        if prefix.len() == k {
            out.push(prefix.iter().map(|&i| points[i]).collect());
            return;
        }
        for i in 0..points.len() {
            if !prefix.contains(&i) {
                prefix.push(i);
                extend(points, k, prefix, out);
                prefix.pop();
            }
        }
    }
    let mut out = Vec::new();
    extend(points, k, &mut Vec::new(), &mut out);
    out
}

fn finite(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("must be a finite number; got {v}")))
    }
}

fn positive(key: &str, v: f64, unit: &str) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("must be a positive finite number ({unit}); got {v}")))
    }
}

fn non_negative(key: &str, v: f64, unit: &str) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("must be a finite number >= 0 ({unit}); got {v}")))
    }
}

fn in_range(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        let lo = if lo == f64::MIN_POSITIVE { "0 (exclusive)".to_owned() } else { lo.to_string() };
        Err(ConfigError::new(key, format!("must be between {lo} and {hi}; got {v}")))
    }
}

fn parse_table(text: &str, what: &str) -> Result<Table, ConfigError> {
    text.parse::<Table>().map_err(|e| ConfigError::new("", format!("{what} is not valid TOML: {e}")))
}

/// Tables merge key by key; any other value (arrays included) replaces.
fn merge(base: &mut Table, over: Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(Value::Table(b)), Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// `a.b.c=value`: the value as TOML (`0.9`, `true`, `[1, 2]`, `"q"`), or
/// as a bare string when it is not TOML (`q_htn`).
fn apply_override(table: &mut Table, assignment: &str) -> Result<(), ConfigError> {
    let (key, raw) = assignment.split_once('=').ok_or_else(|| {
        ConfigError::new(
            "",
            format!("--set '{assignment}' is not of the form key=value (e.g. world.acceptance_radius=0.9)"),
        )
    })?;
    let key = key.trim();
    let parts: Vec<&str> = key.split('.').collect();
    if key.is_empty() || parts.iter().any(|p| p.is_empty()) {
        return Err(ConfigError::new(key, "--set needs a dotted key such as world.acceptance_radius"));
    }
    let value = format!("v = {raw}")
        .parse::<Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(raw.trim().to_owned()));
    let mut node = table;
    for (i, part) in parts.iter().enumerate() {
        let path = parts[..=i].join(".");
        if i + 1 == parts.len() {
            if !node.contains_key(*part) && path != "experiment.start_sets" {
                let known: Vec<&String> = node.keys().collect();
                return Err(ConfigError::new(
                    key,
                    format!("unknown key '{part}'; known keys here: {}", join(&known)),
                ));
            }
            node.insert((*part).to_owned(), value);
            return Ok(());
        }
        if !node.contains_key(*part) {
            let known: Vec<&String> = node.keys().collect();
            return Err(ConfigError::new(path, format!("unknown table; known keys here: {}", join(&known))));
        }
        node = match node.get_mut(*part) {
            Some(Value::Table(t)) => t,
            _ => return Err(ConfigError::new(path, "is a value, not a table; it has no keys")),
        };
    }
    unreachable!("the loop returns at the last part")
}

fn join(keys: &[&String]) -> String {
    keys.iter().map(|k| k.as_str()).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests;
