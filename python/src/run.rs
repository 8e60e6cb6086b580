//! `sef.Run`: a run or an exported model at its latest iteration: its settings and curves,
//! its networks' tables on every cell ([`sef::tables`]), and `sef eval`'s figures.

use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use sef::Method;
use sef::env::N_ACTIONS;
use sef::evaluate::EvalStarts;
use sef::tables::CellTables;

use crate::background;
use crate::errors::{OrRaise, guard, invalid};
use crate::map::Map;
use crate::values::{config_dict, count, flag, index, positive, size};

/// A run (a run folder's checkpoint, or a model folder from `sef export`) at its latest
/// iteration.
#[pyclass(module = "sef", name = "Run", frozen)]
pub struct Run {
    path: PathBuf,
    run: Mutex<sef::Run>,
    map: Py<Map>,
    /// Computed once: the parameters of a loaded or finished run do not change.
    tables: Mutex<Option<Arc<CellTables>>>,
}

/// A lock that a panic while it was held (caught at the boundary) does not make unusable:
/// nothing half-changed stays behind, as the run's state is only read here.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A table of the run's as numpy columns by name ([`sef::curves::columns`]): counts as
/// int64, the others float32.
fn columns<'py, T: sef::curves::Table>(py: Python<'py>, body: &str) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, col) in sef::curves::columns::<T>(body, T::FILE).or_raise()? {
        match col {
            sef::curves::Column::Counts(v) => d.set_item(name, v.into_pyarray(py))?,
            sef::curves::Column::Values(v) => d.set_item(name, v.into_pyarray(py))?,
        }
    }
    Ok(d)
}

impl Run {
    pub fn new(py: Python<'_>, path: PathBuf, run: sef::Run) -> PyResult<Self> {
        let map = Py::new(py, Map::of(run.map.clone()))?;
        Ok(Run {
            path,
            run: Mutex::new(run),
            map,
            tables: Mutex::new(None),
        })
    }

    /// The tables, computed on first use with the GIL released.
    fn tables(&self, py: Python<'_>) -> PyResult<Arc<CellTables>> {
        py.detach(|| {
            let mut cached = lock(&self.tables);
            if let Some(t) = &*cached {
                return Ok(t.clone());
            }
            let t = Arc::new(CellTables::of(&lock(&self.run))?);
            *cached = Some(t.clone());
            Ok(t)
        })
        .or_raise()
    }

    fn task(&self, what: &str, task: &Bound<'_, PyAny>) -> PyResult<usize> {
        let n = self.map.get().map.n_tasks();
        index(what, task, n, |k| format!("the map has tasks 0..{}, not {k}", n - 1))
    }
}

#[pymethods]
impl Run {
    /// The run's folder (or the checkpoint or model folder it was loaded from).
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    #[getter]
    fn map(&self, py: Python<'_>) -> Py<Map> {
        self.map.clone_ref(py)
    }

    /// The map's grid ([height, width] of `#`, `.` and goal digits): `run.map.grid`.
    #[getter]
    fn grid<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.map.bind(py).getattr("grid")
    }

    /// The map's oracle regions, or None: `run.map.regions`.
    #[getter]
    fn regions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.map.bind(py).getattr("regions")
    }

    /// Shortest distances to each task's goal, [tasks, cells]: `run.map.distances`.
    #[getter]
    fn distances<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.map.bind(py).getattr("distances")
    }

    #[getter]
    fn method(&self) -> String {
        lock(&self.run).config.method.to_string()
    }

    /// The run's settings: the keys of its `config.toml`.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        config_dict(py, &lock(&self.run).config)
    }

    /// Iterations completed.
    #[getter]
    fn iteration(&self) -> usize {
        lock(&self.run).iteration
    }

    /// Transitions over all tasks so far.
    #[getter]
    fn env_steps(&self) -> u64 {
        lock(&self.run).env_steps
    }

    #[getter]
    fn n_tasks(&self) -> usize {
        self.map.get().map.n_tasks()
    }

    /// False for a model export (no optimizer state: it evaluates, it does not train on).
    #[getter]
    fn resumable(&self) -> bool {
        lock(&self.run).resumable
    }

    /// `curves.csv` as numpy columns by name: one entry per iteration and task.
    #[getter]
    fn curves<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        columns::<sef::curves::CurveRow<f32>>(py, &lock(&self.run).curves)
    }

    /// `zmaps.csv` as numpy columns by name (empty but for z runs).
    #[getter]
    fn zmaps<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        columns::<sef::curves::ZmapRow>(py, &lock(&self.run).zmaps)
    }

    /// π_task(a | s) on every free cell: float32 [cells, 8], rows summing to one, actions in
    /// `sef.ACTIONS` order.
    fn policy<'py>(&self, py: Python<'py>, task: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        guard(|| {
            let k = self.task("task", task)?;
            let t = self.tables(py)?;
            let flat: Vec<f32> = t.pi[k].iter().flatten().copied().collect();
            Ok(Array2::from_shape_vec((t.pi[k].len(), N_ACTIONS), flat)
                .expect("8 actions per cell")
                .into_pyarray(py))
        })
    }

    /// V_task(s) on every free cell: float32 [cells].
    fn value<'py>(&self, py: Python<'py>, task: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        guard(|| {
            let k = self.task("task", task)?;
            Ok(self.tables(py)?.v[k].clone().into_pyarray(py))
        })
    }

    /// Z_ij(share | s) on every free cell, before the bound Z_c: float32 [cells] (z runs;
    /// Z_ij is Z_ji).
    fn z_share<'py>(
        &self,
        py: Python<'py>,
        i: &Bound<'py, PyAny>,
        j: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        guard(|| {
            let method = lock(&self.run).config.method;
            if method != Method::Z {
                return Err(invalid("z_share", format!("a {method} run has no sharing network Z")));
            }
            let (i, j) = (self.task("i", i)?, self.task("j", j)?);
            Ok(self.tables(py)?.z_share(i, j).or_raise()?.to_vec().into_pyarray(py))
        })
    }

    /// `sef eval`: each task's policy from `episodes` random starts (or one from every free
    /// cell), sampled (or greedy), seeded by `seed`. Returns its table's columns by name:
    /// task, episodes, success_rate, redundant_steps, return. Ctrl-C stops it (no results).
    /// `greedy` and `every_cell` default to False (None stands for the default).
    #[pyo3(
        signature = (episodes=None, *, greedy=None, every_cell=None, seed=None, threads=None),
        text_signature = "($self, episodes=None, *, greedy=False, every_cell=False, seed=None, threads=None)"
    )]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        episodes: Option<&Bound<'py, PyAny>>,
        greedy: Option<&Bound<'py, PyAny>>,
        every_cell: Option<&Bound<'py, PyAny>>,
        seed: Option<&Bound<'py, PyAny>>,
        threads: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        guard(|| {
            // `sef eval`'s defaults: 100 episodes, seed 0.
            let n = episodes.map(|e| positive("episodes", e)).transpose()?;
            let greedy = greedy.map(|g| flag("greedy", g)).transpose()?.unwrap_or(false);
            let every_cell = every_cell.map(|e| flag("every_cell", e)).transpose()?.unwrap_or(false);
            let seed = seed.map(|s| count("seed", s)).transpose()?.unwrap_or(0);
            let starts = match (every_cell, n) {
                (true, None) => EvalStarts::EveryCell,
                (true, Some(n)) => {
                    return Err(invalid(
                        "episodes",
                        format!(
                            "episodes={n} with every_cell=True: every_cell runs one episode from every free cell of \
                             each task; give episodes or every_cell=True, not both"
                        ),
                    ));
                }
                (false, n) => EvalStarts::Random(n.unwrap_or(100)),
            };
            let threads = background::threads(py, size("threads", threads)?)?;
            let evals = background::run(py, threads, None, |reporter: &background::Reporter<_>| {
                sef::evaluate::evaluate(&mut lock(&self.run), starts, greedy, seed, &reporter.stop)
            })?;
            let d = PyDict::new(py);
            let col = |f: fn(&sef::evaluate::TaskEval) -> f32| evals.iter().map(f).collect::<Vec<f32>>();
            let ids: Vec<i64> = evals.iter().map(|e| e.task as i64).collect();
            let counts: Vec<i64> = evals.iter().map(|e| e.episodes as i64).collect();
            d.set_item("task", ids.into_pyarray(py))?;
            d.set_item("episodes", counts.into_pyarray(py))?;
            d.set_item("success_rate", col(|e| e.stats.success_rate).into_pyarray(py))?;
            d.set_item("redundant_steps", col(|e| e.stats.redundant_steps).into_pyarray(py))?;
            d.set_item("return", col(|e| e.stats.mean_return).into_pyarray(py))?;
            Ok(d)
        })
    }

    fn __repr__(&self) -> String {
        let run = lock(&self.run);
        format!(
            "<sef.Run {} on {}, iteration {}/{}: {}>",
            run.config.method,
            run.map.name,
            run.iteration,
            run.config.iterations,
            self.path.display()
        )
    }
}
