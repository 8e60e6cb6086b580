//! One task of a map, stepped from Python: the episodes of training (its dynamics, rewards,
//! action limit and start cells), one transition at a time, for the Gymnasium environment
//! `sef.GridWorld` (python/sef/envs.py); and `sef.replay`, the engine's own episode loop.

use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::episodes::Episodes;
use crate::errors::{guard, invalid};
use crate::map::Map;
use crate::settings::{ENV_KEYS, Settings, action, free_cell, task_of};
use crate::values::count;

/// Task `task` of a map under a config's episode rules, one transition at a time.
#[pyclass(module = "sef._sef", name = "TaskWorld")]
pub struct TaskWorld {
    episodes: Episodes,
}

#[pymethods]
impl TaskWorld {
    #[new]
    #[pyo3(signature = (map=None, task=None, **settings))]
    fn new(
        map: Option<&Bound<'_, PyAny>>,
        task: Option<&Bound<'_, PyAny>>,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        guard(|| {
            let settings = Settings::new(map, settings, ENV_KEYS)?;
            let mut tasks = settings.tasks()?;
            let k = match task {
                Some(t) => task_of(&tasks[0].map, "task", t)?,
                None => 0,
            };
            Ok(TaskWorld {
                episodes: tasks.swap_remove(k),
            })
        })
    }

    /// Starts an episode and returns its cell: `start` if given, else the next start of
    /// training's schedule; `seed` first restarts the schedule as a run of that seed draws
    /// it (seeded starts; a start table has no seed).
    #[pyo3(signature = (seed=None, start=None))]
    fn reset(&mut self, seed: Option<&Bound<'_, PyAny>>, start: Option<&Bound<'_, PyAny>>) -> PyResult<usize> {
        guard(|| {
            let seed = seed.map(|s| count("seed", s)).transpose()?;
            let start = start.map(|s| free_cell(&self.episodes.map, "start", s)).transpose()?;
            if let Some(seed) = seed {
                self.episodes.reseed(seed);
            }
            Ok(self.episodes.reset(start))
        })
    }

    /// A start argument (a free cell or its (x, y)), checked: its cell.
    fn start(&self, start: &Bound<'_, PyAny>) -> PyResult<usize> {
        guard(|| free_cell(&self.episodes.map, "start", start))
    }

    /// One action: (next cell, reward, terminated at the task's goal, truncated at the
    /// action limit).
    fn step(&mut self, action_: &Bound<'_, PyAny>) -> PyResult<(usize, f32, bool, bool)> {
        guard(|| {
            let a = action(action_)?;
            self.episodes
                .step(a)
                .ok_or_else(|| invalid("step", "no episode under way: call reset() first"))
        })
    }

    /// (x, y) of a free cell.
    fn position(&self, cell: &Bound<'_, PyAny>) -> PyResult<(usize, usize)> {
        let p = self.episodes.map.cells[free_cell(&self.episodes.map, "cell", cell)?];
        Ok((p.x, p.y))
    }

    /// Shortest number of moves from a free cell to the task's goal.
    fn distance(&self, cell: &Bound<'_, PyAny>) -> PyResult<u32> {
        Ok(self.episodes.field.at(free_cell(&self.episodes.map, "cell", cell)?))
    }

    #[getter]
    fn map(&self) -> Map {
        Map::of((*self.episodes.map).clone())
    }

    #[getter]
    fn task(&self) -> usize {
        self.episodes.task
    }

    #[getter]
    fn n_cells(&self) -> usize {
        self.episodes.map.cells.len()
    }

    #[getter]
    fn max_steps(&self) -> usize {
        self.episodes.rules.max_steps
    }

    #[getter]
    fn step_reward(&self) -> f32 {
        self.episodes.rules.step_reward
    }

    #[getter]
    fn goal_reward(&self) -> f32 {
        self.episodes.rules.goal_reward
    }

    #[getter]
    fn rollouts(&self) -> usize {
        self.episodes.rollouts
    }

    /// An independent copy: it continues exactly as this one would.
    fn __copy__(&self) -> Self {
        TaskWorld {
            episodes: self.episodes.clone(),
        }
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.__copy__()
    }

    /// Pickled as its whole state (map, rules, start schedule, the episode under way).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyDict>,))> {
        let restore = py.import("sef._sef")?.getattr("_task_world")?;
        Ok((restore, (self.episodes.state(py)?,)))
    }
}

/// A seed argument (`GridWorld.reset(seed=...)`), checked as every seed is: a whole number
/// in 0..2**64.
#[pyfunction]
pub fn _seed(seed: &Bound<'_, PyAny>) -> PyResult<u64> {
    guard(|| count("seed", seed))
}

/// A [`TaskWorld`] from its pickled state.
#[pyfunction]
pub fn _task_world(state: &Bound<'_, PyAny>) -> PyResult<TaskWorld> {
    guard(|| {
        Ok(TaskWorld {
            episodes: Episodes::from_state(state, None)?,
        })
    })
}

/// Replays `actions` from `start` through the engine's episode loop (`sef::rollout::
/// run_episode`, what training runs): the episode ends at the task's goal, after
/// `max_steps` actions, or when the actions run out. Returns its states (s_0..s_n), actions,
/// rewards and whether it terminated.
#[pyfunction]
#[pyo3(signature = (map, task, start, actions, **settings))]
pub fn replay<'py>(
    py: Python<'py>,
    map: &Bound<'py, PyAny>,
    task: &Bound<'py, PyAny>,
    start: &Bound<'py, PyAny>,
    actions: &Bound<'py, PyAny>,
    settings: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    guard(|| {
        let settings = Settings::new(
            Some(map),
            settings,
            &["config", "max_steps", "step_reward", "goal_reward"],
        )?;
        let (c, map) = settings.resolve()?;
        let task = task_of(&map, "task", task)?;
        let start = free_cell(&map, "start", start)?;
        let not_a_list = || {
            let given = actions.repr().map_or_else(|_| "?".to_string(), |r| r.to_string());
            invalid(
                "actions",
                format!("expected a sequence of actions in 0..7, got {given}"),
            )
        };
        if actions.is_instance_of::<PyString>() {
            return Err(not_a_list());
        }
        let actions = actions
            .try_iter()
            .map_err(|_| not_a_list())?
            .map(|a| action(&a?))
            .collect::<PyResult<Vec<usize>>>()?;
        let mut rules = c.rules();
        rules.max_steps = rules.max_steps.min(actions.len());
        let mut next = actions.iter();
        let ep = sef::rollout::run_episode(&map, &rules, task, start, |_| *next.next().expect("an action per step"));
        // Actions after the episode's end would be dropped without a word: refused.
        if ep.actions.len() < actions.len() {
            let why = if ep.terminated {
                "at the task's goal".to_string()
            } else {
                format!("at the action limit, max_steps = {}", c.max_steps)
            };
            return Err(invalid(
                "actions",
                format!(
                    "the episode ended after {} of the {} actions given ({why}); give at most {}",
                    ep.actions.len(),
                    actions.len(),
                    ep.actions.len()
                ),
            ));
        }
        let d = PyDict::new(py);
        let states: Vec<i64> = ep.states.iter().map(|&s| s as i64).collect();
        let taken: Vec<i64> = ep.actions.iter().map(|&a| a as i64).collect();
        d.set_item("states", states.into_pyarray(py))?;
        d.set_item("actions", taken.into_pyarray(py))?;
        d.set_item("rewards", ep.rewards.into_pyarray(py))?;
        d.set_item("terminated", ep.terminated)?;
        Ok(d)
    })
}
