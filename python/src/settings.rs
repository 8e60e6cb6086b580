//! The environments' arguments, checked before anything is made: the map and episode
//! settings (the config and the keys of it given over it, checked as training checks
//! them), tasks, actions and cells.

use std::sync::Arc;

use numpy::{PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use sef::env::N_ACTIONS;
use sef::{Method, TrainConfig};

use crate::episodes::Episodes;
use crate::errors::{OrRaise, invalid};
use crate::map::Map;
use crate::values::{config, index, name, number, size, whole, wrong};

/// The keyword arguments an environment takes besides its map: the config (a TOML file or
/// a dict of its keys) and the keys of it that shape episodes, given over it.
pub const ENV_KEYS: &[&str] = &[
    "config",
    "max_steps",
    "step_reward",
    "goal_reward",
    "starts",
    "rollouts",
];

/// An environment's map and episode settings: (the config, the map) checked as training
/// checks them.
pub struct Settings<'py> {
    map: Option<Bound<'py, PyAny>>,
    given: Option<Bound<'py, PyDict>>,
}

impl<'py> Settings<'py> {
    /// The settings of keyword arguments `given`, each of them one of `keys`.
    pub fn new(map: Option<&Bound<'py, PyAny>>, given: Option<&Bound<'py, PyDict>>, keys: &[&str]) -> PyResult<Self> {
        for key in given.iter().flat_map(|d| d.keys()) {
            let key: String = key.extract()?;
            if !keys.contains(&key.as_str()) {
                return Err(invalid(
                    key,
                    format!("not a setting of this environment; expected one of {}", keys.join(", ")),
                ));
            }
        }
        Ok(Settings {
            map: map.cloned(),
            given: given.cloned(),
        })
    }

    /// Setting `key`, None when not given or given as None.
    fn get(&self, key: &str) -> PyResult<Option<Bound<'py, PyAny>>> {
        let Some(d) = &self.given else { return Ok(None) };
        Ok(d.get_item(key)?.filter(|v| !v.is_none()))
    }

    /// A reward setting.
    fn reward(&self, key: &str) -> PyResult<Option<f32>> {
        self.get(key)?.map(|v| Ok(number(key, &v)? as f32)).transpose()
    }

    /// The config and the map these settings give.
    pub fn resolve(&self) -> PyResult<(TrainConfig, sef::env::Map)> {
        let mut c = config(self.get("config")?.as_ref())?;
        c.max_steps = size("max_steps", self.get("max_steps")?.as_ref())?.unwrap_or(c.max_steps);
        c.step_reward = self.reward("step_reward")?.unwrap_or(c.step_reward);
        c.goal_reward = self.reward("goal_reward")?.unwrap_or(c.goal_reward);
        c.rollouts = size("rollouts", self.get("rollouts")?.as_ref())?.unwrap_or(c.rollouts);
        if let Some(s) = self.get("starts")? {
            c.starts = name("starts", &s)?;
        }
        // An environment trains nothing: no method's needs (an oracle's regions, Z's second
        // task) apply to it.
        c.method = Method::Independent;
        c.validate().or_raise()?;
        let map = match &self.map {
            Some(m) => Map::from_arg("map", m)?,
            None => sef::env::Map::load(&c.map).or_raise()?,
        };
        Ok((c, map))
    }

    /// Every task's episodes under these settings, each before its first reset.
    pub fn tasks(&self) -> PyResult<Vec<Episodes>> {
        let (c, map) = self.resolve()?;
        let table = c.start_table(&map).or_raise()?;
        let fields = sef::env::distance_fields(&map);
        let (_, schedule) = sef::train::world_parts(&c, &map, &fields, table.as_ref()).or_raise()?;
        let (map, schedule) = (Arc::new(map), Arc::new(schedule));
        Ok(fields
            .into_iter()
            .enumerate()
            .map(|(task, field)| Episodes {
                map: map.clone(),
                field: Arc::new(field),
                task,
                rules: c.rules(),
                schedule: schedule.clone(),
                rollouts: c.rollouts,
                episodes: 0,
                cell: None,
                last: None,
                steps: 0,
            })
            .collect())
    }
}

/// A task number of a map, checked.
pub fn task_of(map: &sef::env::Map, what: &str, task: &Bound<'_, PyAny>) -> PyResult<usize> {
    index(what, task, map.n_tasks(), |k| {
        format!("map {} has tasks 0..{}, not {k}", map.name, map.n_tasks() - 1)
    })
}

/// An action argument, checked.
pub fn action(obj: &Bound<'_, PyAny>) -> PyResult<usize> {
    index("action", obj, N_ACTIONS, |a| {
        format!("expected 0..{}, got {a}", N_ACTIONS - 1)
    })
}

/// What a free cell argument may be.
const CELL: &str = "a free cell's index or its (x, y)";

/// A free cell argument of `map`, checked: its index, or its (x, y) (a tuple, a list or a
/// numpy array of two whole numbers).
pub fn free_cell(map: &sef::env::Map, what: &str, obj: &Bound<'_, PyAny>) -> PyResult<usize> {
    // A wrong type says what a cell may be, not only "a whole number".
    let typed = |e: PyErr, expected: &str| {
        if e.is_instance_of::<PyTypeError>(obj.py()) {
            wrong(what, expected, obj)
        } else {
            e
        }
    };
    let array = obj.cast::<PyUntypedArray>().ok();
    if array.as_ref().is_some_and(|a| a.ndim() > 1) {
        return Err(wrong(what, CELL, obj));
    }
    let pair =
        obj.is_instance_of::<PyTuple>() || obj.is_instance_of::<PyList>() || array.is_some_and(|a| a.ndim() == 1);
    if pair {
        if obj.len()? != 2 {
            return Err(wrong(what, CELL, obj));
        }
        let coordinate = |i: usize| whole(what, &obj.get_item(i)?).map_err(|e| typed(e, "(x, y) of two whole numbers"));
        let (x, y) = (coordinate(0)?, coordinate(1)?);
        let cell = usize::try_from(x)
            .ok()
            .zip(usize::try_from(y).ok())
            .and_then(|(x, y)| map.cell_at(sef::env::Pos::new(x, y)));
        return cell.ok_or_else(|| invalid(what, format!("({x}, {y}) is not a free cell of map {}", map.name)));
    }
    index(what, obj, map.cells.len(), |c| {
        format!("map {} has free cells 0..{}, not {c}", map.name, map.cells.len() - 1)
    })
    .map_err(|e| typed(e, CELL))
}
