//! `sef.train`, `sef.resume` and `sef.load`: the entry points that train or open a run
//! folder and return a `sef.Run`.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use pyo3::types::PyString;
use sef::train::Overrides;
use sef::{Backend, Method};

use crate::background::{self, Figures};
use crate::errors::{OrRaise, err, guard};
use crate::run::Run;
use crate::values::{flag, name, path, run_seed, shipped, size};

/// The folders that calls in this process are training: the library's lock tells another
/// process from this one only by PID, and a second call on one of these folders comes from
/// another thread of this process.
static TRAINING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// A folder's entry in [`TRAINING`] while it trains.
struct Training(PathBuf);

impl Training {
    fn start(folder: &Path) -> Self {
        let key = folder.canonicalize().unwrap_or_else(|_| folder.to_path_buf());
        TRAINING.lock().unwrap_or_else(|p| p.into_inner()).push(key.clone());
        Training(key)
    }

    /// The library's refusal to lock `folder`, in Python's words when a call of this
    /// process holds it.
    fn busy(e: sef::Error, folder: &Path) -> PyErr {
        let key = folder.canonicalize().unwrap_or_else(|_| folder.to_path_buf());
        // Registered, or not yet (another thread has the lock and is about to register):
        // the lock file names this process as its holder either way.
        let holder_is_us = matches!(&e, sef::Error::Busy(m) if m.contains(&format!("(PID {})", std::process::id())));
        let ours = holder_is_us || TRAINING.lock().unwrap_or_else(|p| p.into_inner()).contains(&key);
        match e {
            sef::Error::Busy(_) if ours => err(sef::Error::Busy(format!(
                "{}: in use by another thread of this process (a sef.train or sef.resume still running); wait for it \
                 to finish or stop it",
                folder.display()
            ))),
            e => err(e),
        }
    }
}

impl Drop for Training {
    fn drop(&mut self) {
        let mut folders = TRAINING.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(i) = folders.iter().position(|f| *f == self.0) {
            folders.swap_remove(i);
        }
    }
}

/// A stop by Ctrl-C (or a KeyboardInterrupt from `progress`), with Python's way to go on:
/// the library's message names the CLI's `sef train --resume`.
fn interrupted(py: Python<'_>, e: PyErr, folder: &Path) -> PyErr {
    let iteration = sef::train::checkpoint::completed_iterations(&folder.join("checkpoint"));
    match iteration {
        Some(i) if e.is_instance_of::<PyKeyboardInterrupt>(py) => {
            let d = folder.display().to_string();
            let quoted = PyString::new(py, &d).repr().map(|r| r.to_string()).unwrap_or(d.clone());
            PyKeyboardInterrupt::new_err(format!(
                "interrupted: checkpoint written at iteration {i} in {d}; continue with sef.resume({quoted})"
            ))
        }
        _ => e,
    }
}

/// Trains `run` into its locked `folder` on `threads` threads (see [`background::run`]),
/// reporting each iteration's figures to `progress`.
fn train_in(
    py: Python<'_>,
    mut run: sef::Run,
    folder: sef::files::FolderLock,
    threads: usize,
    progress: Option<&Bound<'_, PyAny>>,
) -> PyResult<Run> {
    let path = folder.path().to_path_buf();
    let _training = Training::start(&path);
    let run = background::run(py, threads, progress, |reporter| {
        let trained = run.train_in(&folder, &reporter.stop, &mut |run, log| {
            reporter.report(|| Figures {
                iteration: run.iteration,
                iterations: run.config.iterations,
                env_steps: run.env_steps,
                redundant_steps: log.tasks.iter().map(|t| t.stats.redundant_steps).collect(),
                success_rate: log.tasks.iter().map(|t| t.stats.success_rate).collect(),
                mean_return: log.tasks.iter().map(|t| t.stats.mean_return).collect(),
                policy_loss: (0..log.tasks.len())
                    .map(|k| log.losses.policy[run.agent.net_of(k)])
                    .collect(),
                value_loss: (0..log.tasks.len())
                    .map(|k| log.losses.value[run.agent.net_of(k)])
                    .collect(),
            })
        });
        // The lock is released once the run is on disk.
        drop(folder);
        trained.map(|()| run)
    })
    .map_err(|e| interrupted(py, e, &path))?;
    Run::new(py, path, run)
}

/// `sef train`: one method on one map, writing the folder `sef train` writes (config.toml,
/// run.toml, curves.csv, zmaps.csv, checkpoint/); the same arguments give the same files.
/// Arguments left None take the config's values (`config`: a TOML file or a dict of its
/// keys; else the defaults), as the CLI's flags do.
/// `force` defaults to False (None stands for the default).
#[pyfunction]
#[pyo3(
    signature = (map=None, method=None, rollouts=None, iterations=None, seed=None, out=None, config=None, threads=None, progress=None, *, backend=None, checkpoint_every=None, force=None),
    text_signature = "(map=None, method=None, rollouts=None, iterations=None, seed=None, out=None, config=None, threads=None, progress=None, *, backend=None, checkpoint_every=None, force=False)"
)]
#[allow(clippy::too_many_arguments)]
pub fn train(
    py: Python<'_>,
    map: Option<&Bound<'_, PyAny>>,
    method: Option<&Bound<'_, PyAny>>,
    rollouts: Option<&Bound<'_, PyAny>>,
    iterations: Option<&Bound<'_, PyAny>>,
    seed: Option<&Bound<'_, PyAny>>,
    out: Option<&Bound<'_, PyAny>>,
    config: Option<&Bound<'_, PyAny>>,
    threads: Option<&Bound<'_, PyAny>>,
    progress: Option<&Bound<'_, PyAny>>,
    backend: Option<&Bound<'_, PyAny>>,
    checkpoint_every: Option<&Bound<'_, PyAny>>,
    force: Option<&Bound<'_, PyAny>>,
) -> PyResult<Run> {
    guard(|| {
        let force = force.map(|f| flag("force", f)).transpose()?.unwrap_or(false);
        let maps = "a shipped map's name (sef.maps.NAMES) or a path (str or os.PathLike)";
        let overrides = Overrides {
            map: map.map(|m| shipped("map", "sef.maps", maps, m)).transpose()?,
            method: method.map(|m| name::<Method>("method", m)).transpose()?,
            rollouts: size("rollouts", rollouts)?,
            iterations: size("iterations", iterations)?,
            seed: seed.map(run_seed).transpose()?,
            backend: backend.map(|b| name::<Backend>("backend", b)).transpose()?,
            checkpoint_every: size("checkpoint_every", checkpoint_every)?,
        };
        let config = overrides.apply(crate::values::config(config)?);
        let out = match out {
            Some(o) => path("out", o)?,
            None => sef::train::default_folder(&config),
        };
        let threads = background::threads(py, size("threads", threads)?)?;
        let (run, folder, aside) = py
            .detach(|| sef::train::fresh(config, &out, force))
            .map_err(|e| Training::busy(e, &out))?;
        if let Some(aside) = aside {
            let message = format!("moved the run in {} aside to {}", out.display(), aside.display());
            py.import("warnings")?.call_method1("warn", (message,))?;
        }
        train_in(py, run, folder, threads, progress)
    })
}

/// `sef train --resume`: continues the run in `path` from its latest checkpoint, bit for bit,
/// with the settings it was trained with (`iterations` to train further).
#[pyfunction]
#[pyo3(signature = (path, iterations=None, *, backend=None, threads=None, progress=None))]
pub fn resume(
    py: Python<'_>,
    path: &Bound<'_, PyAny>,
    iterations: Option<&Bound<'_, PyAny>>,
    backend: Option<&Bound<'_, PyAny>>,
    threads: Option<&Bound<'_, PyAny>>,
    progress: Option<&Bound<'_, PyAny>>,
) -> PyResult<Run> {
    guard(|| {
        let dir = crate::values::path("path", path)?;
        let iterations = size("iterations", iterations)?;
        let backend = backend.map(|b| name::<Backend>("backend", b)).transpose()?;
        let threads = background::threads(py, size("threads", threads)?)?;
        exists(&dir)?;
        let (run, folder) = py
            .detach(|| sef::train::resume(&dir, iterations, backend))
            .map_err(|e| Training::busy(e, &dir))?;
        train_in(py, run, folder, threads, progress)
    })
}

/// A folder to read a run from, refused as missing (`MissingFileError`, a
/// `FileNotFoundError`) when it is not there.
fn exists(dir: &Path) -> PyResult<()> {
    match std::fs::metadata(dir) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(err(sef::Error::io(dir, e))),
        // Anything else (a file, no permission) is the library's to say.
        _ => Ok(()),
    }
}

/// Opens a run folder, a checkpoint folder or a model folder (`sef export`, or a shipped
/// model's name: `sef.models`), as `sef eval` does; `backend` evaluates on another backend
/// than the run trained on.
#[pyfunction]
#[pyo3(signature = (path, *, backend=None))]
pub fn load(py: Python<'_>, path: &Bound<'_, PyAny>, backend: Option<&Bound<'_, PyAny>>) -> PyResult<Run> {
    guard(|| {
        let models = "a shipped model's name (sef.models.NAMES) or a path (str or os.PathLike)";
        let dir = shipped("path", "sef.models", models, path)?;
        let backend = backend.map(|b| name::<Backend>("backend", b)).transpose()?;
        exists(&dir)?;
        let run = py
            .detach(|| sef::train::checkpoint::load_with(&dir, backend))
            .or_raise()?;
        Run::new(py, dir, run)
    })
}
