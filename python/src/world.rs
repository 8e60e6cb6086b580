//! One task of a map, stepped from Python: the episodes of training (its dynamics, rewards,
//! action limit and start cells), one transition at a time, for the Gymnasium environment
//! `sef.GridWorld` (python/sef/envs.py). Every transition is `sef::env::grid::step`.

use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use sef::env::grid::step;
use sef::env::{DistanceField, N_ACTIONS, Rules, StartSchedule};
use sef::{Method, TrainConfig};

use crate::errors::{OrRaise, guard, invalid};
use crate::map::Map;
use crate::values::{config, count, name, size};

/// The episode settings a config holds, with the arguments given over them: (the config,
/// the map) checked as training checks them.
#[allow(clippy::too_many_arguments)]
fn settings(
    map: Option<&Bound<'_, PyAny>>,
    task: u64,
    config_arg: Option<&Bound<'_, PyAny>>,
    max_steps: Option<&Bound<'_, PyAny>>,
    step_reward: Option<f32>,
    goal_reward: Option<f32>,
    starts: Option<&str>,
    rollouts: Option<&Bound<'_, PyAny>>,
) -> PyResult<(TrainConfig, sef::env::Map, usize)> {
    let mut c = config(config_arg)?;
    c.max_steps = size("max_steps", max_steps)?.unwrap_or(c.max_steps);
    c.step_reward = step_reward.unwrap_or(c.step_reward);
    c.goal_reward = goal_reward.unwrap_or(c.goal_reward);
    c.rollouts = size("rollouts", rollouts)?.unwrap_or(c.rollouts);
    if let Some(s) = starts {
        c.starts = name("starts", s)?;
    }
    // An environment trains nothing: no method's needs (an oracle's regions, Z's second
    // task) apply to it.
    c.method = Method::Independent;
    c.validate().or_raise()?;
    let map = match map {
        Some(m) => Map::from_arg(m)?,
        None => sef::env::Map::load(&c.map).or_raise()?,
    };
    let task = task as usize;
    if task >= map.n_tasks() {
        return Err(invalid(
            "task",
            format!("map {} has tasks 0..{}, not {task}", map.name, map.n_tasks() - 1),
        ));
    }
    Ok((c, map, task))
}

/// Task `task` of a map under a config's episode rules, one transition at a time.
#[pyclass(module = "sef._sef", name = "TaskWorld")]
pub struct TaskWorld {
    map: sef::env::Map,
    field: DistanceField,
    task: usize,
    rules: Rules,
    /// Training's start cells: episode e of iteration it starts at `starts(it, E)[e]`.
    schedule: StartSchedule,
    rollouts: usize,
    /// Episodes started from the schedule since it was last seeded.
    episodes: usize,
    /// The agent's cell, and the actions taken, in the episode under way (None before the
    /// first reset and once it has ended).
    cell: Option<usize>,
    steps: usize,
}

#[pymethods]
impl TaskWorld {
    #[new]
    #[pyo3(signature = (map=None, task=None, config=None, max_steps=None, step_reward=None, goal_reward=None, starts=None, rollouts=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        map: Option<&Bound<'_, PyAny>>,
        task: Option<&Bound<'_, PyAny>>,
        config: Option<&Bound<'_, PyAny>>,
        max_steps: Option<&Bound<'_, PyAny>>,
        step_reward: Option<f32>,
        goal_reward: Option<f32>,
        starts: Option<&str>,
        rollouts: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        guard(|| {
            let task = task.map(|t| count("task", t)).transpose()?.unwrap_or(0);
            let (c, map, task) = settings(map, task, config, max_steps, step_reward, goal_reward, starts, rollouts)?;
            let table = c.start_table(&map).or_raise()?;
            let fields = sef::env::distance_fields(&map);
            let (_, schedule) = sef::train::world_parts(&c, &map, &fields, table.as_ref()).or_raise()?;
            Ok(TaskWorld {
                field: fields.into_iter().nth(task).expect("task checked"),
                task,
                rules: c.rules(),
                schedule,
                rollouts: c.rollouts,
                episodes: 0,
                cell: None,
                steps: 0,
                map,
            })
        })
    }

    /// Starts an episode and returns its cell: `start` if given, else the next start of
    /// training's schedule; `seed` first restarts the schedule as a run of that seed draws
    /// it (seeded starts; a start table has no seed).
    #[pyo3(signature = (seed=None, start=None))]
    fn reset(&mut self, seed: Option<&Bound<'_, PyAny>>, start: Option<&Bound<'_, PyAny>>) -> PyResult<usize> {
        guard(|| {
            if let Some(seed) = seed {
                let seed = count("seed", seed)?;
                if let StartSchedule::Seeded { .. } = self.schedule {
                    self.schedule = StartSchedule::seeded(&self.map, seed);
                }
                self.episodes = 0;
            }
            let cell = match start {
                Some(s) => {
                    let c = count("start", s)? as usize;
                    if c >= self.map.cells.len() {
                        return Err(invalid(
                            "start",
                            format!(
                                "map {} has free cells 0..{}, not {c}",
                                self.map.name,
                                self.map.cells.len() - 1
                            ),
                        ));
                    }
                    c
                }
                None => {
                    let (iteration, e) = (self.episodes / self.rollouts + 1, self.episodes % self.rollouts);
                    self.episodes += 1;
                    self.schedule
                        .start_cells(iteration, e + 1)
                        .last()
                        .expect("a start per episode")
                }
            };
            self.cell = Some(cell);
            self.steps = 0;
            Ok(cell)
        })
    }

    /// One action: (next cell, reward, terminated at the task's goal, truncated at the
    /// action limit).
    fn step(&mut self, action: &Bound<'_, PyAny>) -> PyResult<(usize, f32, bool, bool)> {
        guard(|| {
            let a = count("action", action)? as usize;
            if a >= N_ACTIONS {
                return Err(invalid("action", format!("expected 0..{}, got {a}", N_ACTIONS - 1)));
            }
            let Some(cell) = self.cell else {
                return Err(invalid("step", "no episode under way: call reset() first"));
            };
            let (next, reward, terminated) = step(&self.map, &self.rules, self.task, cell, a);
            self.steps += 1;
            // Training's episodes end at the goal or after `max_steps` actions.
            let truncated = !terminated && self.steps >= self.rules.max_steps;
            self.cell = (!terminated && !truncated).then_some(next);
            Ok((next, reward, terminated, truncated))
        })
    }

    /// (x, y) of a free cell.
    fn position(&self, cell: usize) -> PyResult<(usize, usize)> {
        let p = self
            .map
            .cells
            .get(cell)
            .ok_or_else(|| invalid("cell", format!("no free cell {cell}")))?;
        Ok((p.x, p.y))
    }

    /// Shortest number of moves from a free cell to the task's goal.
    fn distance(&self, cell: usize) -> PyResult<u32> {
        self.field
            .get(cell)
            .ok_or_else(|| invalid("cell", format!("no free cell {cell}")))
    }

    #[getter]
    fn map(&self) -> Map {
        Map::of(self.map.clone())
    }

    #[getter]
    fn task(&self) -> usize {
        self.task
    }

    #[getter]
    fn n_cells(&self) -> usize {
        self.map.cells.len()
    }

    #[getter]
    fn max_steps(&self) -> usize {
        self.rules.max_steps
    }

    #[getter]
    fn step_reward(&self) -> f32 {
        self.rules.step_reward
    }

    #[getter]
    fn goal_reward(&self) -> f32 {
        self.rules.goal_reward
    }

    #[getter]
    fn rollouts(&self) -> usize {
        self.rollouts
    }
}

/// Replays `actions` from `start` through the engine's episode loop (`sef::rollout::
/// run_episode`, what training runs): the episode ends at the task's goal, after
/// `max_steps` actions, or when the actions run out. Returns its states (s_0..s_n), actions,
/// rewards and whether it terminated.
#[pyfunction]
#[pyo3(signature = (map, task, start, actions, config=None, max_steps=None, step_reward=None, goal_reward=None))]
#[allow(clippy::too_many_arguments)]
pub fn replay<'py>(
    py: Python<'py>,
    map: &Bound<'py, PyAny>,
    task: &Bound<'py, PyAny>,
    start: &Bound<'py, PyAny>,
    actions: Vec<Bound<'py, PyAny>>,
    config: Option<&Bound<'py, PyAny>>,
    max_steps: Option<&Bound<'py, PyAny>>,
    step_reward: Option<f32>,
    goal_reward: Option<f32>,
) -> PyResult<Bound<'py, PyDict>> {
    guard(|| {
        let task = count("task", task)?;
        let (c, map, task) = settings(Some(map), task, config, max_steps, step_reward, goal_reward, None, None)?;
        let start = count("start", start)? as usize;
        if start >= map.cells.len() {
            return Err(invalid("start", format!("map {} has no free cell {start}", map.name)));
        }
        let actions = actions
            .iter()
            .map(|a| match count("action", a)? as usize {
                a if a < N_ACTIONS => Ok(a),
                a => Err(invalid("action", format!("expected 0..{}, got {a}", N_ACTIONS - 1))),
            })
            .collect::<PyResult<Vec<usize>>>()?;
        let mut rules = c.rules();
        rules.max_steps = rules.max_steps.min(actions.len());
        let mut next = actions.iter();
        let ep = sef::rollout::run_episode(&map, &rules, task, start, |_| *next.next().expect("an action per step"));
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
