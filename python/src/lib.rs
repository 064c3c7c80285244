//! `perpetua._core`: the in-process engine with its decisions taken from
//! Python (the PettingZoo environment of `python/perpetua`), the built-in
//! agents for Python to drive, and the Rust experiment's episodes to
//! compare them with. The semantics are those of
//! docs/python-environment.md; this module only converts between Python and the core.

use std::path::PathBuf;

use perpetua_agent::{Algorithm, Controller, SourceCounts, Telemetry};
use perpetua_engine::config::Config;
use perpetua_engine::episode::EpisodeResult;
use perpetua_engine::{episode_specs, run_episodes};
use perpetua_env::{Env, EnvError, EpisodeRecipe, IllegalAction, Snapshot};
use perpetua_world::{Cell, Direction, Move, OtherUav, TimeReward, UavState};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

/// A way-point as Python sees it: `(ix, iy, iz)`.
type PyCell = (i32, i32, i32);

/// Another UAV as the planner knows it: id, way-point, move target.
type PyOther = (usize, PyCell, Option<PyCell>);

/// One UAV's part of a step: observation fields, state index, action
/// mask, tau, others.
type UavView = (Vec<i64>, u64, Vec<i8>, f64, Vec<PyOther>);

fn py_cell(c: Cell) -> PyCell {
    (c.ix, c.iy, c.iz)
}

fn state_of_fields(f: &[i64], bubbles: usize) -> PyResult<UavState> {
    let bad = || {
        PyValueError::new_err(format!(
            "an observation is {} integers (way-point ix iy iz, {bubbles} time rewards 0-2, direction 0-4); got {f:?}",
            bubbles + 4
        ))
    };
    if f.len() != bubbles + 4 {
        return Err(bad());
    }
    let index = |v: i64| i32::try_from(v).map_err(|_| bad());
    let time_rewards = f[3..3 + bubbles]
        .iter()
        .map(|&c| u64::try_from(c).ok().and_then(TimeReward::from_code).ok_or_else(bad))
        .collect::<PyResult<_>>()?;
    let direction = u8::try_from(f[3 + bubbles]).ok().and_then(Direction::from_value).ok_or_else(bad)?;
    Ok(UavState { waypoint: Cell::new(index(f[0])?, index(f[1])?, index(f[2])?), time_rewards, direction })
}

/// A Python value as TOML, for a configuration key.
fn toml_value(v: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    if let Ok(b) = v.cast::<PyBool>() {
        return Ok(toml::Value::Boolean(b.is_true()));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(
            v.extract::<i64>()
                .map_err(|_| PyValueError::new_err(format!("{key}: {v} does not fit a 64-bit integer")))?,
        ));
    }
    if let Ok(f) = v.cast::<PyFloat>() {
        return Ok(toml::Value::Float(f.value()));
    }
    if let Ok(s) = v.cast::<PyString>() {
        return Ok(toml::Value::String(s.to_str()?.to_owned()));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        return Ok(toml::Value::Table(toml_table(d, key)?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items = v.try_iter()?.enumerate().map(|(i, item)| toml_value(&item?, &format!("{key}[{i}]")));
        return Ok(toml::Value::Array(items.collect::<PyResult<_>>()?));
    }
    // numpy scalars and other numbers
    if let Ok(i) = v.extract::<i64>() {
        return Ok(toml::Value::Integer(i));
    }
    if let Ok(f) = v.extract::<f64>() {
        return Ok(toml::Value::Float(f));
    }
    Err(PyValueError::new_err(format!(
        "{key}: a {} is not a configuration value; give a bool, int, float, str, list or dict",
        v.get_type().name()?
    )))
}

fn toml_table(d: &Bound<'_, PyDict>, prefix: &str) -> PyResult<toml::Table> {
    let mut table = toml::Table::new();
    for (k, v) in d.iter() {
        let k: String = k.extract().map_err(|_| {
            PyValueError::new_err(format!("{prefix}: configuration keys are strings, got {k}"))
        })?;
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        table.insert(k, toml_value(&v, &key)?);
    }
    Ok(table)
}

fn load_config(
    world_file: Option<PathBuf>,
    config: Option<&Bound<'_, PyDict>>,
    set: Option<Vec<String>>,
) -> PyResult<Config> {
    let layer = config.map(|d| toml_table(d, "")).transpose()?.unwrap_or_default();
    Config::load_layers(world_file.as_deref(), layer, &set.unwrap_or_default())
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

/// A Rust error of the environment as Python's: a bad argument is a
/// ValueError, a call the episode does not allow a RuntimeError (the
/// Python side raises its ResetNeeded first).
fn py_err(e: EnvError) -> PyErr {
    match e {
        EnvError::Invalid(m) => PyValueError::new_err(m),
        EnvError::ResetNeeded(m) => PyRuntimeError::new_err(m),
    }
}

/// The environment (perpetua_env::Env: its semantics and their tests live
/// there), its values converted for Python.
#[pyclass(module = "perpetua._core")]
struct Core {
    env: Env,
}

#[pymethods]
impl Core {
    #[new]
    #[pyo3(signature = (world_file=None, config=None, set=None, seed_label="external".to_owned()))]
    fn new(
        world_file: Option<PathBuf>,
        config: Option<&Bound<'_, PyDict>>,
        set: Option<Vec<String>>,
        seed_label: String,
    ) -> PyResult<Self> {
        Ok(Self { env: Env::new(load_config(world_file, config, set)?, &seed_label) })
    }

    /// The environment of a configuration given as a world file's text
    /// (`config_toml()`'s), for copies.
    #[staticmethod]
    fn from_toml(text: &str, seed_label: String) -> PyResult<Self> {
        let layer: toml::Table =
            text.parse().map_err(|e| PyValueError::new_err(format!("a configuration: {e}")))?;
        let config =
            Config::load_layers(None, layer, &[]).map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Self { env: Env::new(config, &seed_label) })
    }

    /// The recipe of a copy: (the next seed, and mid-episode its seed,
    /// starts, every step's (uav, action) pairs and the turn-based form's
    /// actions so far), for `restore`.
    #[allow(clippy::type_complexity)]
    fn snapshot(
        &self,
    ) -> (u64, &'static str, Option<(u64, Vec<Vec<i64>>, Vec<Vec<(usize, i64)>>, Vec<(usize, i64)>)>) {
        let s = self.env.snapshot();
        (s.next_seed, s.illegal_action.name(), s.episode.map(|e| (e.seed, e.starts, e.steps, e.chosen)))
    }

    /// Becomes the copy `snapshot` describes, replaying its episode.
    #[allow(clippy::type_complexity)]
    fn restore(
        &mut self,
        snapshot: (u64, String, Option<(u64, Vec<Vec<i64>>, Vec<Vec<(usize, i64)>>, Vec<(usize, i64)>)>),
    ) -> PyResult<()> {
        let (next_seed, mode, episode) = snapshot;
        let illegal_action = IllegalAction::from_name(&mode).map_err(py_err)?;
        let episode =
            episode.map(|(seed, starts, steps, chosen)| EpisodeRecipe { seed, starts, steps, chosen });
        self.env.restore(&Snapshot { next_seed, illegal_action, episode }).map_err(py_err)
    }

    /// What a step does with an illegal action: "raise" (a ValueError) or
    /// "drop" (the agent acts again, at the same time; `dropped()` says
    /// whose).
    fn set_illegal_action(&mut self, mode: &str) -> PyResult<()> {
        self.env.set_illegal_action(IllegalAction::from_name(mode).map_err(py_err)?);
        Ok(())
    }

    /// Whose actions the last step dropped as illegal.
    fn dropped(&self) -> PyResult<Vec<bool>> {
        Ok(self.env.dropped().map_err(py_err)?.to_vec())
    }

    /// Each agent's episode so far: pops, cumulative_reward,
    /// states_visited, decisions, illegal_actions.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.env
            .stats()
            .map_err(py_err)?
            .into_iter()
            .map(|s| {
                let d = PyDict::new(py);
                d.set_item("pops", s.pops)?;
                d.set_item("cumulative_reward", s.cumulative_reward)?;
                d.set_item("states_visited", s.states_visited)?;
                d.set_item("decisions", s.decisions)?;
                d.set_item("illegal_actions", s.illegal_actions)?;
                Ok(d)
            })
            .collect()
    }

    /// The whole world as numbers: per UAV x, y, z; per bubble in the world
    /// (1) or not (0) and its relapse timer; the time.
    fn state(&self) -> PyResult<Vec<f64>> {
        self.env.state().map_err(py_err)
    }

    /// The bounds of `state()`: (low, high).
    fn state_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.env.state_bounds()
    }

    /// UAVs (agents).
    #[getter]
    fn uavs(&self) -> usize {
        self.env.uavs()
    }

    /// Way-points along x, y and z.
    #[getter]
    fn grid_size(&self) -> (u32, u32, u32) {
        let [x, y, z] = self.env.config().world.grid.size;
        (x, y, z)
    }

    /// The grid's low corner (metres) and way-point spacing (metres).
    #[getter]
    fn grid_geometry(&self) -> ([f64; 3], f64) {
        let g = &self.env.config().world.grid;
        (g.origin, g.spacing)
    }

    /// Each bubble's registered place, metres, in state order.
    #[getter]
    fn bubble_positions(&self) -> Vec<[f64; 3]> {
        self.env.config().world.bubbles.iter().map(|b| b.position).collect()
    }

    /// Bubble names, in state order.
    #[getter]
    fn bubbles(&self) -> Vec<String> {
        self.env.config().world.bubbles.iter().map(|b| b.name.clone()).collect()
    }

    /// Number of states (the dense index runs below it).
    #[getter]
    fn state_count(&self) -> u64 {
        self.env.space().size()
    }

    /// The moves, in action order.
    #[getter]
    fn moves(&self) -> Vec<&'static str> {
        Move::ALL.iter().map(|m| m.name()).collect()
    }

    /// Episode length, simulated seconds.
    #[getter]
    fn duration_s(&self) -> f64 {
        self.env.config().duration_s
    }

    /// The configuration's seed: the first reset's without one.
    #[getter]
    fn seed(&self) -> u64 {
        self.env.config().seed
    }

    /// The name hashed into the seeds in place of an algorithm's.
    #[getter]
    fn seed_label(&self) -> &str {
        self.env.seed_label()
    }

    /// The experiment's start sets, as way-points.
    #[getter]
    fn start_sets(&self) -> Vec<Vec<PyCell>> {
        self.env.config().start_sets().into_iter().map(|s| s.into_iter().map(py_cell).collect()).collect()
    }

    /// The configuration in force, as a world file would give it.
    fn config_toml(&self) -> PyResult<String> {
        toml::to_string(self.env.config()).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// Starts an episode seeded with `seed` (else the next of the seeds
    /// that follow the last one given), from `starts` (else a start set
    /// drawn with the seed), run to its first decision; returns the seed.
    #[pyo3(signature = (seed=None, starts=None))]
    fn reset(&mut self, seed: Option<u64>, starts: Option<Vec<Vec<i64>>>) -> PyResult<u64> {
        self.env.reset(seed, starts.as_deref()).map_err(py_err)
    }

    /// Checks `action` for `uav`: a ValueError names the agent and its
    /// legal moves.
    fn check_action(&self, uav: usize, action: i64) -> PyResult<()> {
        self.env.check_action(uav, action).map_err(py_err)
    }

    /// One step: `actions` pairs UAV ids with actions, one for every
    /// acting UAV; runs until a decision is awaited or the episode ends.
    fn step(&mut self, actions: Vec<(usize, i64)>) -> PyResult<()> {
        self.env.step(&actions).map_err(py_err)
    }

    /// The UAV whose action the turn-based form awaits, None once the
    /// episode is over.
    fn select(&self) -> PyResult<Option<usize>> {
        self.env.select().map_err(py_err)
    }

    /// The selected UAV's action, checked; whether the world ran (every
    /// acting UAV has acted).
    fn act(&mut self, action: i64) -> PyResult<bool> {
        self.env.act(action).map_err(py_err)
    }

    /// The UAVs whose decisions are awaited, in id order.
    fn acting(&self) -> PyResult<Vec<usize>> {
        Ok(self.env.acting().map_err(py_err)?.to_vec())
    }

    /// Simulated time, s.
    fn time(&self) -> PyResult<f64> {
        self.env.time().map_err(py_err)
    }

    /// Whether the episode has run its duration.
    fn finished(&self) -> PyResult<bool> {
        self.env.finished().map_err(py_err)
    }

    /// Bubbles credited to each UAV in the last step; those credited
    /// before a UAV's first decision come in the step after it.
    fn rewards(&self) -> PyResult<Vec<u32>> {
        Ok(self.env.rewards().map_err(py_err)?.to_vec())
    }

    /// Bubbles credited to each UAV so far.
    fn pops(&self) -> PyResult<Vec<u32>> {
        Ok(self.env.pops().map_err(py_err)?.to_vec())
    }

    /// Collision events so far.
    fn collisions(&self) -> PyResult<u64> {
        self.env.collisions().map_err(py_err)
    }

    /// Simulated time since `uav`'s last decision (since t = 0 before its
    /// first).
    fn tau(&self, uav: usize) -> PyResult<f64> {
        self.env.tau(uav).map_err(py_err)
    }

    /// `uav`'s observation: the state's fields, its dense index and the
    /// action mask.
    fn observe(&self, uav: usize) -> PyResult<(Vec<i64>, u64, Vec<i8>)> {
        let o = self.env.observe(uav).map_err(py_err)?;
        Ok((o.fields, o.state_index, o.action_mask))
    }

    /// Everything a step returns, in one call: (time, finished, acting
    /// UAVs, rewards, and per UAV its observation's fields, state index
    /// and action mask, its tau and its others).
    #[allow(clippy::type_complexity)]
    fn view(&self) -> PyResult<(f64, bool, Vec<usize>, Vec<u32>, Vec<UavView>)> {
        let uavs = (0..self.env.uavs())
            .map(|u| {
                let (fields, index, mask) = self.observe(u)?;
                Ok((fields, index, mask, self.tau(u)?, self.others(u)?))
            })
            .collect::<PyResult<_>>()?;
        Ok((self.time()?, self.finished()?, self.acting()?, self.rewards()?, uavs))
    }

    /// What `uav`'s planner knows of every other UAV: (id, way-point,
    /// move target or None).
    fn others(&self, uav: usize) -> PyResult<Vec<PyOther>> {
        let others = self.env.others(uav).map_err(py_err)?;
        Ok(others.iter().map(|o| (o.uav, py_cell(o.waypoint), o.target.map(py_cell))).collect())
    }

    /// The episode's seed.
    fn episode_seed(&self) -> PyResult<u64> {
        self.env.episode_seed().map_err(py_err)
    }

    /// The episode's start way-points.
    fn episode_starts(&self) -> PyResult<Vec<PyCell>> {
        Ok(self.env.episode_starts().map_err(py_err)?.iter().map(|&c| py_cell(c)).collect())
    }

    /// The seed of `uav`'s agent stream in this episode, derived as the
    /// experiment derives it.
    fn agent_seed(&self, uav: usize) -> PyResult<u64> {
        self.env.agent_seed(uav).map_err(py_err)
    }
}

/// A built-in agent (Algorithm 1 or 2, or a baseline) for Python to drive
/// through the environment.
#[pyclass(module = "perpetua._core")]
struct BuiltInAgent {
    controller: Controller,
    bubbles: usize,
}

fn algorithm(name: &str) -> PyResult<Algorithm> {
    Algorithm::from_name(name).map_err(PyValueError::new_err)
}

#[pymethods]
impl BuiltInAgent {
    /// `algorithm`'s agent for `uav` in `core`'s episode, seeded as the
    /// experiment seeds it.
    #[new]
    fn new(core: &Core, uav: usize, algorithm_name: &str) -> PyResult<Self> {
        let algorithm = algorithm(algorithm_name)?;
        let seed = core.agent_seed(uav)?;
        let c = core.env.config();
        Ok(Self {
            controller: Controller::new(uav, algorithm, c.agent, &c.world, seed),
            bubbles: c.world.bubbles.len(),
        })
    }

    /// Decides the move (its action index) in the observed state at
    /// simulated time `t`, knowing `others` (the info's).
    fn decide(
        &mut self,
        observation: Vec<i64>,
        t: f64,
        others: Vec<(usize, PyCell, Option<PyCell>)>,
    ) -> PyResult<usize> {
        let state = state_of_fields(&observation, self.bubbles)?;
        let cell = |c: PyCell| Cell::new(c.0, c.1, c.2);
        let others: Vec<OtherUav> = others
            .into_iter()
            .map(|(uav, w, t)| OtherUav { uav, waypoint: cell(w), target: t.map(cell) })
            .collect();
        Ok(self.controller.decide(t, &state, &others).mv.index())
    }

    /// Learns from the last decision's move: the bubbles credited since
    /// and the state reached. Returns the new Q(s, a), or None when no
    /// decision awaited its result.
    fn learn(&mut self, reward: u32, observation: Vec<i64>) -> PyResult<Option<f64>> {
        let reached = state_of_fields(&observation, self.bubbles)?;
        Ok(self.controller.learn(reward, &reached))
    }

    /// Whether a decision awaits its move's result.
    #[getter]
    fn awaiting_result(&self) -> bool {
        self.controller.awaiting_result()
    }

    /// The learning telemetry (docs/graph.md).
    fn telemetry<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        telemetry_dict(py, self.controller.telemetry())
    }

    /// The state dictionary: dense state index -> q per action (None for
    /// moves off the pruned list).
    fn q_table(&self) -> Vec<(u64, Vec<Option<f64>>)> {
        let mut t: Vec<(u64, Vec<Option<f64>>)> = self
            .controller
            .dictionary()
            .entries()
            .map(|(i, v)| (i, Move::ALL.iter().map(|&m| v.q(m)).collect()))
            .collect();
        t.sort_by_key(|e| e.0);
        t
    }
}

fn telemetry_dict<'py>(py: Python<'py>, t: &Telemetry) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("cumulative_reward", t.cumulative_reward)?;
    d.set_item("rewards", t.rewards)?;
    d.set_item("states_visited", t.states_visited)?;
    d.set_item("decisions", t.decisions)?;
    d.set_item("moves_finished", t.moves_finished)?;
    d.set_item("eps", t.eps)?;
    d.set_item("sources", sources_dict(py, &t.sources)?)?;
    Ok(d)
}

/// Where the actions came from, as the telemetry and the episodes give it.
fn sources_dict<'py>(py: Python<'py>, s: &SourceCounts) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("random", s.random)?;
    d.set_item("optimal", s.optimal)?;
    d.set_item("planner", s.planner)?;
    d.set_item("no_plan", s.no_plan)?;
    Ok(d)
}

fn episode_dict<'py>(py: Python<'py>, r: &EpisodeResult) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("algorithm", r.spec.algorithm.name())?;
    d.set_item("starts", r.spec.starts.iter().map(|&c| py_cell(c)).collect::<Vec<_>>())?;
    let last = r.last();
    d.set_item("t", last.t)?;
    d.set_item("collisions", last.collisions)?;
    d.set_item("off_target_pops", r.off_target_pops)?;
    d.set_item("failed_moves", r.failed_moves)?;
    let uavs = PyList::empty(py);
    for u in &last.uavs {
        let e = PyDict::new(py);
        e.set_item("cumulative_reward", u.cumulative_reward)?;
        e.set_item("pops", u.pops)?;
        e.set_item("states_visited", u.states_visited)?;
        e.set_item("decisions", u.decisions)?;
        e.set_item("eps", u.eps)?;
        e.set_item("sources", sources_dict(py, &u.sources)?)?;
        uavs.append(e)?;
    }
    d.set_item("uavs", uavs)?;
    Ok(d)
}

/// The Rust experiment's episodes (what `perpetua` runs and writes to
/// episodes.csv) for the configuration: every algorithm over every start
/// set, each episode's final metrics.
#[pyfunction]
#[pyo3(signature = (world_file=None, config=None, set=None, threads=0))]
fn experiment<'py>(
    py: Python<'py>,
    world_file: Option<PathBuf>,
    config: Option<&Bound<'py, PyDict>>,
    set: Option<Vec<String>>,
    threads: usize,
) -> PyResult<Bound<'py, PyList>> {
    let config = load_config(world_file, config, set)?;
    let specs = episode_specs(&config);
    let results = py.detach(|| run_episodes(&config, &specs, threads, &|_| {}));
    let list = PyList::empty(py);
    for r in &results {
        list.append(episode_dict(py, r)?)?;
    }
    Ok(list)
}

/// Two samples of a metric compared as the experiment compares two
/// algorithms (docs/experiment.md): means, sample sds and the two-sided
/// p-values of Welch's t, Mann-Whitney U and Brown-Forsythe.
#[pyfunction]
fn compare<'py>(py: Python<'py>, a: Vec<f64>, b: Vec<f64>) -> PyResult<Bound<'py, PyDict>> {
    if a.len() < 2 || b.len() < 2 {
        return Err(PyValueError::new_err(format!(
            "each sample needs at least 2 values (episodes); got {} and {}",
            a.len(),
            b.len()
        )));
    }
    // A NaN or an infinity has no rank and no mean: the statistics panicked
    // on it, and a Rust panic reached Python as a BaseException.
    for (name, sample) in [("a", &a), ("b", &b)] {
        if let Some((i, v)) = sample.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "sample {name}: value {i} is {v}; every value must be a finite number"
            )));
        }
    }
    let t = perpetua_engine::stats::TwoSamples::of(&a, &b);
    let d = PyDict::new(py);
    d.set_item("n_a", t.a.n)?;
    d.set_item("n_b", t.b.n)?;
    d.set_item("mean_a", t.a.mean)?;
    d.set_item("mean_b", t.b.mean)?;
    d.set_item("sd_a", t.a.sd)?;
    d.set_item("sd_b", t.b.sd)?;
    d.set_item("welch_p", t.welch_p)?;
    d.set_item("mann_whitney_p", t.mann_whitney_p)?;
    d.set_item("brown_forsythe_p", t.brown_forsythe_p)?;
    Ok(d)
}

/// Checks a configuration as the command line does: the error names the
/// key and what is allowed.
#[pyfunction]
#[pyo3(signature = (world_file=None, config=None, set=None))]
fn check_config(
    world_file: Option<PathBuf>,
    config: Option<&Bound<'_, PyDict>>,
    set: Option<Vec<String>>,
) -> PyResult<()> {
    load_config(world_file, config, set).map(|_| ())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ALGORITHMS", Algorithm::ALL.map(Algorithm::name).to_vec())?;
    m.add_class::<Core>()?;
    m.add_class::<BuiltInAgent>()?;
    m.add_function(wrap_pyfunction!(experiment, m)?)?;
    m.add_function(wrap_pyfunction!(check_config, m)?)?;
    m.add_function(wrap_pyfunction!(compare, m)?)?;
    Ok(())
}
