//! `playroom._room`: the playroom of `shared/room` for Python. One [`Room`] is one playroom in
//! this process, the one our actors step; [`Rooms`] steps many of them at once outside the GIL, on
//! long-lived threads or in worker processes (`pool`, `process`; [`serve`] is a worker's loop). The Gymnasium classes around them are Python (`python/playroom/env.py`); this
//! module only moves frames, actions and ground truth across, with the checks an actor makes.
//!
//! An action is refused (ValueError, nothing stepped) if it has the wrong length or a non-finite
//! value; values outside [−1, 1] are clipped, as the playroom clips an actor's.

use std::path::Path;

use protocol::Config;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use room::playroom::Playroom;

mod pool;
mod process;
use pool::{Pool, PoolError, Spread};

/// The resolved config of `path` with `overrides` (`section.key=value`), refused with the message
/// our command-line tools print for the same mistake.
fn load_config(path: &str, overrides: Vec<String>) -> PyResult<Config> {
    Config::load(Path::new(path), &overrides).map_err(|e| PyValueError::new_err(chain(&e)))
}

/// An error with its causes, as `anyhow`'s `{:#}` prints them in our binaries.
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s = format!("{s}: {c}");
        cause = c.source();
    }
    s
}

/// The config of a room drawn in this (the user's) process: lavapipe unless `overrides` name a
/// backend. Mesa's GL driver loads its LLVM into the process with global symbols, and torch's
/// triton, loaded after it (`import triton`, or an optimizer's first step), then crashes in LLVM's
/// option registry; lavapipe's LLVM stays private. The frames are the same bytes. A worker process
/// of `Rooms(..., processes=True)` imports no torch and draws with the profile's backend.
fn in_process(mut config: Config, overrides: &[String]) -> Config {
    if !overrides.iter().any(|o| o.split('=').next().map(str::trim) == Some("playroom.render_backend")) {
        config.playroom.render_backend = protocol::config::RenderBackend::Vulkan;
    }
    config
}

fn new_playroom(config: &Config, seed: u64) -> PyResult<Playroom> {
    Playroom::new(&config.playroom, seed, None).map_err(|e| PyRuntimeError::new_err(format!("cannot build the playroom: {}", chain(&e))))
}

/// 2 + 6 × n_objects.
fn action_dim(config: &Config) -> usize {
    protocol::wire::ActionLayout::new(config.playroom.n_objects).dim()
}

/// (height, width) of a frame.
fn image_shape(config: &Config) -> (usize, usize) {
    (config.playroom.image_height as usize, config.playroom.image_width as usize)
}

/// `bytes` as rows of `dim` little-endian f32, or None if it is not a whole number of rows.
fn rows_of(bytes: &[u8], dim: usize) -> Option<Vec<Vec<f32>>> {
    (dim > 0 && bytes.len().is_multiple_of(dim * 4)).then(|| {
        bytes.chunks_exact(dim * 4).map(|r| r.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()).collect()
    })
}

/// Why `action` cannot be stepped, if it cannot.
fn check_action(action: &[f32], dim: usize) -> Result<(), String> {
    if action.len() != dim {
        return Err(format!("an action has {dim} values (2 + 6 x n_objects), got {}", action.len()));
    }
    if let Some(i) = action.iter().position(|a| !a.is_finite()) {
        return Err(format!("action[{i}] is {}: actions must be finite", action[i]));
    }
    Ok(())
}

/// A ground truth as the env's `info` dict (keys in `playroom.env`), built here rather than through
/// JSON since a Gymnasium loop reads it every step.
fn info_dict<'py>(py: Python<'py>, t: &protocol::GroundTruth) -> PyResult<Bound<'py, PyDict>> {
    let info = PyDict::new(py);
    info.set_item("play", t.is_play_state())?;
    info.set_item("n_objects", t.n_objects)?;
    info.set_item("n_in_view", t.n_in_view)?;
    info.set_item("n_actionable", t.n_actionable)?;
    info.set_item("mean_distance", t.mean_distance)?;
    info.set_item("agent_position", (t.agent_position[0], t.agent_position[1]))?;
    info.set_item("agent_yaw", t.agent_yaw)?;
    let objects = PyList::empty(py);
    for o in &t.objects[..t.n_objects as usize] {
        let d = PyDict::new(py);
        d.set_item("shape", protocol::SHAPE_NAMES[o.shape_id as usize])?;
        d.set_item("shape_id", o.shape_id)?;
        d.set_item("in_view", o.in_view != 0)?;
        d.set_item("actionable", o.actionable != 0)?;
        d.set_item("distance", o.distance)?;
        d.set_item("centroid", (o.centroid[0], o.centroid[1]))?;
        d.set_item("visible_pixels", o.visible_pixels)?;
        d.set_item("position", (o.position[0], o.position[1], o.position[2]))?;
        objects.append(d)?;
    }
    info.set_item("objects", objects)?;
    Ok(info)
}

/// One playroom.
#[pyclass(module = "playroom._room")]
pub struct Room {
    config: Config,
    playroom: Option<Playroom>,
    /// The scene ended with the last step: its last frame is shown until `reset`.
    over: bool,
}

impl Room {
    fn live(&mut self) -> PyResult<&mut Playroom> {
        self.playroom.as_mut().ok_or_else(|| PyRuntimeError::new_err("this room is closed"))
    }
}

#[pymethods]
impl Room {
    /// A playroom from profile `config` with `overrides`, its first scene drawn from `seed`.
    #[new]
    #[pyo3(signature = (config, overrides = Vec::new(), seed = 0))]
    fn new(config: &str, overrides: Vec<String>, seed: u64) -> PyResult<Room> {
        let config = in_process(load_config(config, overrides.clone())?, &overrides);
        let playroom = new_playroom(&config, seed)?;
        Ok(Room { config, playroom: Some(playroom), over: false })
    }

    /// Start a new scene: the first of the scenes drawn from `seed`, or the next one.
    #[pyo3(signature = (seed = None))]
    fn reset(&mut self, seed: Option<u64>) -> PyResult<()> {
        let playroom = self.live()?;
        match seed {
            Some(seed) => playroom.reseed(seed),
            None => playroom.reset(),
        }
        self.over = false;
        Ok(())
    }

    /// One env step. Returns (the action as it acted: clipped, empty slots and blocked ego-motion
    /// zeroed; whether the scene is over). At a scene's end the frame is its last one.
    fn step(&mut self, py: Python<'_>, action: Vec<f32>) -> PyResult<(Vec<f32>, bool)> {
        if self.over {
            return Err(PyRuntimeError::new_err("the scene is over: call reset() before stepping again"));
        }
        let playroom = self.live()?;
        check_action(&action, playroom.action_dim()).map_err(PyValueError::new_err)?;
        let physics = py.detach(|| {
            let physics = playroom.step_physics(&action);
            playroom.render();
            physics
        });
        self.over = physics.scene_over;
        Ok((physics.masked_action, physics.scene_over))
    }

    /// The current frame: RGB, height x width x 3 bytes, top row first.
    fn frame<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let playroom = self.live()?;
        Ok(PyBytes::new(py, playroom.frame()))
    }

    /// The current frame's ground truth as the env's `info` dict (keys in `playroom.env`).
    fn info<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let t = *self.live()?.ground_truth();
        info_dict(py, &t)
    }

    /// Steps per second of the playroom stepping `actions` (n x action_dim f32, little-endian
    /// bytes) in a native loop, physics + render + readback, without Python between steps: the
    /// baseline of `scripts/bench_gym.py`, on the same frames as the Python envs it times.
    fn native_steps_per_s(&mut self, py: Python<'_>, actions: &[u8]) -> PyResult<f64> {
        let playroom = self.live()?;
        let dim = playroom.action_dim();
        let rows = rows_of(actions, dim).filter(|r| !r.is_empty());
        let rows = rows.ok_or_else(|| PyValueError::new_err(format!("actions must be n x {dim} float32, n >= 1")))?;
        for (i, row) in rows.iter().enumerate() {
            check_action(row, dim).map_err(|e| PyValueError::new_err(format!("row {i}: {e}")))?;
        }
        let seconds = py.detach(|| {
            let start = std::time::Instant::now();
            for row in &rows {
                if playroom.step_physics(row).scene_over {
                    playroom.reset();
                }
                playroom.render();
            }
            start.elapsed().as_secs_f64().max(1e-9)
        });
        self.over = false; // any scene that ended was replaced by the next
        Ok(rows.len() as f64 / seconds)
    }

    /// The current frame's ground truth, as JSON (protocol::GroundTruth).
    fn truth(&mut self) -> PyResult<String> {
        let playroom = self.live()?;
        Ok(serde_json::to_string(playroom.ground_truth()).expect("ground truth serialises"))
    }

    /// The scene counter: 0 for the first scene of a seed, +1 at each reset.
    fn scene_id(&mut self) -> PyResult<u64> {
        Ok(self.live()?.scene_id())
    }

    /// The resolved config, as TOML.
    fn config_toml(&self) -> String {
        self.config.to_toml_string()
    }

    #[getter]
    fn action_dim(&self) -> usize {
        action_dim(&self.config)
    }

    /// (height, width) of a frame.
    #[getter]
    fn image_shape(&self) -> (usize, usize) {
        image_shape(&self.config)
    }

    /// Free the renderer and the physics; any later call but `close` raises.
    fn close(&mut self) {
        self.playroom = None;
    }

    #[getter]
    fn closed(&self) -> bool {
        self.playroom.is_none()
    }
}

/// Many playrooms, stepped together on long-lived threads (one share of them per core), outside
/// the GIL.
#[pyclass(module = "playroom._room")]
pub struct Rooms {
    config: Config,
    /// None once closed.
    pool: Option<Pool>,
    over: Vec<bool>,
}

/// How long a thread of [`Rooms`] spins before it parks: about one step of the cpu profile
/// (0.15 ms) and longer than the Python between two steps of the vector env, so a worker is still
/// awake when the next step is posted and the caller when the worker's share is done; a parked
/// thread costs a wake-up of its core.
const DEFAULT_SPIN_US: u64 = 200;

fn broken(e: PoolError) -> PyErr {
    match e {
        PoolError::Broken(i) => PyRuntimeError::new_err(format!("room {i}: its step panicked; close these rooms")),
        PoolError::Worker(why) => PyRuntimeError::new_err(format!("{why}; close these rooms")),
    }
}

#[pymethods]
impl Rooms {
    /// `n` playrooms of one profile; room i's first scene is drawn from `seeds[i]`. With more
    /// than one core, the caller's thread and one worker per other core each step a share of them:
    /// a thread of this process, or with `processes` a worker process of its own (started with
    /// this interpreter). A waiting thread spins up to `spin_us` microseconds before it parks
    /// (0: parks at once).
    #[new]
    #[pyo3(signature = (config, seeds, overrides = Vec::new(), spin_us = DEFAULT_SPIN_US, processes = false))]
    fn new(py: Python<'_>, config: &str, seeds: Vec<u64>, overrides: Vec<String>, spin_us: u64, processes: bool) -> PyResult<Rooms> {
        if seeds.is_empty() {
            return Err(PyValueError::new_err("at least one room (one seed)"));
        }
        let mut resolved = load_config(config, overrides.clone())?;
        if !processes {
            resolved = in_process(resolved, &overrides);
        }
        let spread = if processes {
            let python: String = py.import("sys")?.getattr("executable")?.extract()?;
            // The folder that holds this package (`playroom/_room*.so` -> its grandparent).
            let module: String = py.import("playroom._room")?.getattr("__file__")?.extract()?;
            let package_dir = Path::new(&module).parent().and_then(Path::parent).map(|d| d.display().to_string()).unwrap_or_default();
            Spread::Processes { python, package_dir, config: config.to_string(), overrides }
        } else {
            Spread::Threads
        };
        let spin = std::time::Duration::from_micros(spin_us);
        let pool = py.detach(|| Pool::new(&resolved, &seeds, spin, spread)).map_err(|e| match e {
            PoolError::Worker(why) => PyRuntimeError::new_err(why),
            other => broken(other),
        })?;
        Ok(Rooms { over: vec![false; pool.len()], config: resolved, pool: Some(pool) })
    }

    /// Room `i` starts a new scene: the first drawn from `seed`, or its next one.
    #[pyo3(signature = (i, seed = None))]
    fn reset(&mut self, py: Python<'_>, i: usize, seed: Option<u64>) -> PyResult<()> {
        let pool = self.pool.as_mut().ok_or_else(|| PyRuntimeError::new_err("these rooms are closed"))?;
        if i >= pool.len() {
            return Err(PyValueError::new_err(format!("no room {i}")));
        }
        py.detach(|| pool.reset(i, seed)).map_err(broken)?;
        self.over[i] = false;
        Ok(())
    }

    /// Step every room whose mask entry is true with its row of `actions` (n x action_dim f32,
    /// little-endian bytes). Returns, in one call since a vector env needs all of it every step:
    /// the masked actions (bytes, same layout), which scenes ended, and then what `frames` and
    /// `summary` return.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &[u8],
        mask: Vec<bool>,
    ) -> PyResult<(Vec<u8>, Vec<bool>, Bound<'py, PyBytes>, Vec<u8>, Vec<u8>, Vec<u8>)> {
        let (n, dim) = (self.live()?.len(), action_dim(&self.config));
        if actions.len() != n * dim * 4 || mask.len() != n {
            return Err(PyValueError::new_err(format!("actions must be {n} x {dim} float32 and the mask {n} booleans")));
        }
        let rows = rows_of(actions, dim).expect("the length was checked");
        for (i, row) in rows.iter().enumerate().filter(|(i, _)| mask[*i]) {
            check_action(row, dim).map_err(|e| PyValueError::new_err(format!("room {i}: {e}")))?;
            if self.over[i] {
                return Err(PyRuntimeError::new_err(format!("room {i}: its scene is over: call reset() before stepping it again")));
            }
        }
        let pool = self.pool.as_mut().ok_or_else(|| PyRuntimeError::new_err("these rooms are closed"))?;
        let results = py.detach(|| pool.step(rows, mask)).map_err(broken)?;
        let mut masked = vec![0u8; n * dim * 4];
        let mut ended = vec![false; n];
        for (i, r) in results.into_iter().enumerate() {
            if let Some(r) = r {
                for (k, v) in r.masked_action.iter().enumerate() {
                    masked[(i * dim + k) * 4..(i * dim + k + 1) * 4].copy_from_slice(&v.to_le_bytes());
                }
                ended[i] = r.scene_over;
                self.over[i] = r.scene_over;
            }
        }
        let frames = self.frames(py)?;
        let (in_view, actionable, distance) = self.summary()?;
        Ok((masked, ended, frames, in_view, actionable, distance))
    }

    /// Every room's frame, n x height x width x 3 bytes.
    fn frames<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let pool = self.live()?;
        let (h, w) = image_shape(&self.config);
        let size = h * w * 3;
        PyBytes::new_with(py, pool.len() * size, |all| {
            for (i, frame) in all.chunks_exact_mut(size).enumerate() {
                pool.frame_into(i, frame).map_err(broken)?;
            }
            Ok(())
        })
    }

    /// What the vector env's `info` holds of every room, without the JSON of `truths`: n_in_view
    /// and n_actionable (u32 each) and mean_distance (f32), each n little-endian values as bytes.
    fn summary(&self) -> PyResult<(Vec<u8>, Vec<u8>, Vec<u8>)> {
        let pool = self.live()?;
        let (mut in_view, mut actionable, mut distance) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..pool.len() {
            let t = pool.truth(i).map_err(broken)?;
            in_view.extend_from_slice(&t.n_in_view.to_le_bytes());
            actionable.extend_from_slice(&t.n_actionable.to_le_bytes());
            distance.extend_from_slice(&t.mean_distance.to_le_bytes());
        }
        Ok((in_view, actionable, distance))
    }

    /// Room `i`'s ground truth as the env's `info` dict.
    fn info<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        let pool = self.live()?;
        if i >= pool.len() {
            return Err(PyValueError::new_err(format!("no room {i}")));
        }
        info_dict(py, &pool.truth(i).map_err(broken)?)
    }

    /// Every room's ground truth, as one JSON list.
    fn truths(&self) -> PyResult<String> {
        let pool = self.live()?;
        let all = (0..pool.len()).map(|i| pool.truth(i).map_err(broken)).collect::<PyResult<Vec<_>>>()?;
        Ok(serde_json::to_string(&all).expect("ground truth serialises"))
    }

    #[getter]
    fn action_dim(&self) -> usize {
        action_dim(&self.config)
    }

    #[getter]
    fn image_shape(&self) -> (usize, usize) {
        image_shape(&self.config)
    }

    /// Stop the threads and free the rooms; any later call but `close` raises.
    fn close(&mut self) {
        self.pool = None;
    }
}

impl Rooms {
    fn live(&self) -> PyResult<&Pool> {
        self.pool.as_ref().ok_or_else(|| PyRuntimeError::new_err("these rooms are closed"))
    }
}

/// A worker process of `Rooms(..., processes=True)`: serve the rooms of `seeds` through the
/// shared file at `region` until its parent stops it or exits. Not for direct use.
#[pyfunction]
fn serve(py: Python<'_>, region: &str, config: &str, overrides: Vec<String>, seeds: Vec<u64>, spin_us: u64) -> PyResult<()> {
    let config = load_config(config, overrides)?;
    let spin = std::time::Duration::from_micros(spin_us);
    py.detach(|| process::serve(Path::new(region), &config, &seeds, spin)).map_err(PyRuntimeError::new_err)
}

#[pymodule]
fn _room(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Room>()?;
    m.add_class::<Rooms>()?;
    m.add_function(wrap_pyfunction!(serve, m)?)?;
    m.add("SHAPE_NAMES", protocol::SHAPE_NAMES.to_vec())?;
    Ok(())
}
