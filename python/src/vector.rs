//! Many copies of a map's tasks stepped in one call into numpy arrays, for the Gymnasium
//! vector environment `sef.VectorGridWorld` (python/sef/vector.py): slot i is task
//! `i % n_tasks` of copy `i / n_tasks`, each slot the episodes of one `sef.GridWorld`. An
//! episode that ends is restarted by the slot's next step, which ignores its action
//! (Gymnasium 1.x's next-step autoreset).

use std::sync::Arc;

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::episodes::Episodes;
use crate::errors::{guard, invalid};
use crate::map::map_from_state;
use crate::settings::{ENV_KEYS, Settings, free_cell};
use crate::values::{count, positive};

/// What one step of every slot returns: next cells, rewards, terminated, truncated, and
/// the info's positions and distances.
type Step<'py> = (
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray2<i64>>,
    Bound<'py, PyArray1<i64>>,
);

/// (x, y) of each slot's cell, [slots, 2], and its distance to the slot's goal.
type Info<'py> = (Bound<'py, PyArray2<i64>>, Bound<'py, PyArray1<i64>>);

#[pyclass(module = "sef._sef", name = "VectorWorld")]
pub struct VectorWorld {
    slots: Vec<Episodes>,
    /// Slots whose episode ended at the last step: their next step restarts them.
    ended: Vec<bool>,
}

impl VectorWorld {
    fn n_tasks(&self) -> usize {
        self.slots[0].map.n_tasks()
    }

    /// The cell of every slot (before the first reset: none yet). A slot whose episode
    /// has ended is on its last cell until its next step.
    fn cells(&self) -> PyResult<Vec<usize>> {
        self.slots
            .iter()
            .map(|s| s.last)
            .collect::<Option<Vec<usize>>>()
            .ok_or_else(|| invalid("step", "no episodes under way: call reset() first"))
    }

    /// The info of every slot's cell.
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Info<'py>> {
        let mut xy = Vec::with_capacity(2 * self.slots.len());
        let mut distance = Vec::with_capacity(self.slots.len());
        for (slot, c) in self.slots.iter().zip(self.cells()?) {
            let p = slot.map.cells[c];
            xy.extend([p.x as i64, p.y as i64]);
            distance.push(slot.field.at(c) as i64);
        }
        let xy = Array2::from_shape_vec((self.slots.len(), 2), xy).expect("two coordinates per slot");
        Ok((xy.into_pyarray(py), distance.into_pyarray(py)))
    }
}

#[pymethods]
impl VectorWorld {
    #[new]
    #[pyo3(signature = (map=None, copies=None, **settings))]
    fn new(
        map: Option<&Bound<'_, PyAny>>,
        copies: Option<&Bound<'_, PyAny>>,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        guard(|| {
            let copies = copies.map(|c| positive("copies", c)).transpose()?.unwrap_or(1);
            let settings = Settings::new(map, settings, ENV_KEYS)?;
            let tasks = settings.tasks()?;
            let slots: Vec<Episodes> = (0..copies).flat_map(|_| tasks.iter().cloned()).collect();
            Ok(VectorWorld {
                ended: vec![false; slots.len()],
                slots,
            })
        })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    #[getter]
    fn copies(&self) -> usize {
        self.slots.len() / self.n_tasks()
    }

    /// The task of every slot.
    #[getter]
    fn tasks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let tasks: Vec<i64> = self.slots.iter().map(|s| s.task as i64).collect();
        tasks.into_pyarray(py)
    }

    #[getter]
    fn map(&self) -> crate::map::Map {
        crate::map::Map::of((*self.slots[0].map).clone())
    }

    #[getter]
    fn max_steps(&self) -> usize {
        self.slots[0].rules.max_steps
    }

    /// Starts every slot's episode: `seeds[i]`, when given, first restarts slot i's start
    /// schedule as a run of that seed draws it (tasks of one seed start alike, as in
    /// training); `starts[i]`, when not None, is slot i's start cell. Returns the cells and
    /// the info's positions and distances.
    #[pyo3(signature = (seeds=None, starts=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<Bound<'py, PyAny>>>,
        starts: Option<Vec<Option<Bound<'py, PyAny>>>>,
    ) -> PyResult<(Bound<'py, PyArray1<i64>>, Info<'py>)> {
        guard(|| {
            let n = self.slots.len();
            if let Some(s) = seeds.as_ref().filter(|s| s.len() != n) {
                return Err(invalid(
                    "seed",
                    format!("expected {n} seeds (one per environment), got {}", s.len()),
                ));
            }
            if let Some(s) = starts.as_ref().filter(|s| s.len() != n) {
                return Err(invalid(
                    "start",
                    format!("expected {n} starts (one per environment), got {}", s.len()),
                ));
            }
            let seeds = seeds
                .map(|s| s.iter().map(|x| count("seed", x)).collect::<PyResult<Vec<u64>>>())
                .transpose()?;
            let starts = match starts {
                Some(s) => s
                    .iter()
                    .zip(&self.slots)
                    .map(|(x, slot)| x.as_ref().map(|x| free_cell(&slot.map, "start", x)).transpose())
                    .collect::<PyResult<Vec<_>>>()?,
                None => vec![None; n],
            };
            for (i, slot) in self.slots.iter_mut().enumerate() {
                if let Some(seeds) = &seeds {
                    slot.reseed(seeds[i]);
                }
                slot.reset(starts[i]);
            }
            self.ended.fill(false);
            let cells: Vec<i64> = self.cells()?.into_iter().map(|c| c as i64).collect();
            Ok((cells.into_pyarray(py), self.info(py)?))
        })
    }

    /// One action per slot (an int64 array, any strides): next cells, rewards, terminated, truncated. A
    /// slot whose episode ended at the last step restarts instead (its action ignored,
    /// reward 0, not ended).
    fn step<'py>(&mut self, py: Python<'py>, actions: PyReadonlyArray1<'py, i64>) -> PyResult<Step<'py>> {
        guard(|| {
            let actions = actions.as_array();
            let n = self.slots.len();
            if actions.len() != n {
                return Err(invalid(
                    "actions",
                    format!("expected {n} actions, got {}", actions.len()),
                ));
            }
            if let Some(&bad) = actions.iter().find(|&&a| !(0..sef::env::N_ACTIONS as i64).contains(&a)) {
                return Err(invalid(
                    "actions",
                    format!("expected 0..{}, got {bad}", sef::env::N_ACTIONS - 1),
                ));
            }
            let mut cells = vec![0i64; n];
            let mut rewards = vec![0f32; n];
            let mut terminated = vec![false; n];
            let mut truncated = vec![false; n];
            for (i, slot) in self.slots.iter_mut().enumerate() {
                if self.ended[i] {
                    cells[i] = slot.reset(None) as i64;
                    self.ended[i] = false;
                    continue;
                }
                let (next, r, term, trunc) = slot
                    .step(actions[i] as usize)
                    .ok_or_else(|| invalid("step", "no episodes under way: call reset() first"))?;
                (cells[i], rewards[i], terminated[i], truncated[i]) = (next as i64, r, term, trunc);
                self.ended[i] = term || trunc;
            }
            let (xy, distance) = self.info(py)?;
            Ok((
                cells.into_pyarray(py),
                rewards.into_pyarray(py),
                terminated.into_pyarray(py),
                truncated.into_pyarray(py),
                xy,
                distance,
            ))
        })
    }

    fn __copy__(&self) -> Self {
        VectorWorld {
            slots: self.slots.clone(),
            ended: self.ended.clone(),
        }
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.__copy__()
    }

    /// Pickled as every slot's state (one copy of the map).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyDict>,))> {
        let slots = PyList::empty(py);
        for s in &self.slots {
            let state = s.state(py)?;
            state.del_item("map")?;
            slots.append(state)?;
        }
        let d = PyDict::new(py);
        d.set_item("map", crate::map::map_state(py, &self.slots[0].map)?)?;
        d.set_item("slots", slots)?;
        d.set_item("ended", self.ended.clone())?;
        Ok((py.import("sef._sef")?.getattr("_vector_world")?, (d,)))
    }
}

/// A [`VectorWorld`] from its pickled state.
#[pyfunction]
pub fn _vector_world(state: &Bound<'_, PyAny>) -> PyResult<VectorWorld> {
    guard(|| {
        let map = Arc::new(map_from_state(&state.get_item("map")?)?);
        let slots = state
            .get_item("slots")?
            .try_iter()?
            .map(|s| Episodes::from_state(&s?, Some(map.clone())))
            .collect::<PyResult<Vec<_>>>()?;
        Ok(VectorWorld {
            ended: state.get_item("ended")?.extract()?,
            slots,
        })
    })
}
