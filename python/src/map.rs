//! `sef.Map`: a validated map file, its grid, regions and distances as numpy arrays; and a
//! map as plain Python values, for pickling.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use sef::env::{DistanceField, Pos, distance_fields};

use crate::errors::{OrRaise, guard, invalid};
use crate::values::{MAP, path, shipped, whole};

/// A map as plain Python values: its text, and the start table it names (resolved
/// against the file it was read from, which a copy elsewhere no longer is beside).
pub fn map_state<'py>(py: Python<'py>, map: &sef::env::Map) -> PyResult<Bound<'py, PyAny>> {
    let table = map.start_table.as_ref().map(|t| t.display().to_string());
    Ok((map.source.as_str(), table).into_pyobject(py)?.into_any())
}

/// The map a [`map_state`] describes.
pub fn map_from_state(state: &Bound<'_, PyAny>) -> PyResult<sef::env::Map> {
    let (source, table): (String, Option<String>) = state.extract()?;
    let mut map = sef::env::Map::parse(&source, "a pickled map").or_raise()?;
    map.start_table = table.map(Into::into);
    Ok(map)
}

/// A map: the grid, the goals, the optional oracle regions (docs/maps.md).
#[pyclass(module = "sef", name = "Map", frozen)]
pub struct Map {
    pub map: sef::env::Map,
    pub fields: Vec<DistanceField>,
}

impl Map {
    pub fn of(map: sef::env::Map) -> Self {
        let fields = distance_fields(&map);
        Map { map, fields }
    }

    /// The map argument `what` of a binding: a `sef.Map`, the path of a map file, or the
    /// name of a map shipped in the package (`sef.maps`).
    pub fn from_arg(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<sef::env::Map> {
        match obj.cast::<Map>() {
            Ok(map) => Ok(map.get().map.clone()),
            Err(_) => sef::env::Map::load(&shipped(what, "sef.maps", MAP, obj)?).or_raise(),
        }
    }

    /// A [height, width] array of one-character strings: `#` on walls, `fill(cell)` on the
    /// free cells.
    fn chars<'py>(&self, py: Python<'py>, fill: impl Fn(usize) -> char) -> PyResult<Bound<'py, PyAny>> {
        let m = &self.map;
        let rows: Vec<String> = (0..m.height)
            .map(|y| {
                (0..m.width)
                    .map(|x| m.cell_at(Pos::new(x, y)).map_or('#', &fill))
                    .collect()
            })
            .collect();
        let np = py.import("numpy")?;
        np.call_method1("array", (rows,))?
            .call_method1("view", ("U1",))?
            .call_method1("reshape", ((m.height, m.width),))
    }
}

#[pymethods]
impl Map {
    /// Reads and validates a map file.
    #[new]
    fn new(path: &Bound<'_, PyAny>) -> PyResult<Self> {
        guard(|| Map::from_arg("path", path).map(Map::of))
    }

    /// Parses and validates a map file's text; `origin` names it in errors.
    #[staticmethod]
    #[pyo3(signature = (text, origin = None), text_signature = "(text, origin='<string>')")]
    fn parse(text: &Bound<'_, PyAny>, origin: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        guard(|| {
            let source = crate::values::text("text", "a map file's text (str)", text)?;
            let origin = match origin {
                Some(o) => crate::values::text("origin", "a str naming the text in errors", o)?,
                None => "<string>".to_string(),
            };
            sef::env::Map::parse(&source, &origin).or_raise().map(Map::of)
        })
    }

    /// One of the paper's maps shipped in the package, by name (`sef.maps.NAMES`).
    #[staticmethod]
    fn paper(py: Python<'_>, name: &Bound<'_, PyAny>) -> PyResult<Self> {
        let file = py.import("sef.maps")?.call_method1("path", (name,))?;
        guard(|| sef::env::Map::load(&path("map", &file)?).or_raise().map(Map::of))
    }

    #[getter]
    fn name(&self) -> &str {
        &self.map.name
    }

    #[getter]
    fn description(&self) -> &str {
        &self.map.description
    }

    /// The text the map was read from.
    #[getter]
    fn source(&self) -> &str {
        &self.map.source
    }

    /// Grid width, outer wall included.
    #[getter]
    fn width(&self) -> usize {
        self.map.width
    }

    #[getter]
    fn height(&self) -> usize {
        self.map.height
    }

    #[getter]
    fn n_tasks(&self) -> usize {
        self.map.n_tasks()
    }

    /// Free cells: the observations of the environments, the rows of the tables.
    #[getter]
    fn n_cells(&self) -> usize {
        self.map.cells.len()
    }

    /// The grid as in the file: [height, width] of `#`, `.` and goal digits.
    #[getter]
    fn grid<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let goal = |cell| self.map.goals.iter().position(|&g| g == cell);
        self.chars(py, |c| {
            goal(c).map_or('.', |k| char::from_digit(k as u32, 10).expect("tasks 0-9"))
        })
    }

    /// The oracle's region letter of every cell ([height, width], `#` on walls), or None.
    #[getter]
    fn regions<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.map
            .regions
            .as_ref()
            .map(|r| self.chars(py, |c| r.letter[c]))
            .transpose()
    }

    /// The groups of tasks that share in each region (`{"a": [[0], [1, 2]], ...}`), or None.
    #[getter]
    fn sharing<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(regions) = &self.map.regions else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        for (letter, groups) in &regions.groups {
            d.set_item(letter.to_string(), groups)?;
        }
        Ok(Some(d))
    }

    /// (x, y) of every free cell, [cells, 2]: x the column, y the row, counting the wall.
    #[getter]
    fn cells<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        let xy: Vec<i64> = self.map.cells.iter().flat_map(|p| [p.x as i64, p.y as i64]).collect();
        Array2::from_shape_vec((self.map.cells.len(), 2), xy)
            .expect("two coordinates per cell")
            .into_pyarray(py)
    }

    /// The free cell at every position, [height, width], -1 on walls.
    #[getter]
    fn cell_index<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        let m = &self.map;
        let ids: Vec<i64> = (0..m.height)
            .flat_map(|y| (0..m.width).map(move |x| m.cell_at(Pos::new(x, y)).map_or(-1, |c| c as i64)))
            .collect();
        Array2::from_shape_vec((m.height, m.width), ids)
            .expect("one id per position")
            .into_pyarray(py)
    }

    /// The goal cell of each task.
    #[getter]
    fn goals<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let goals: Vec<i64> = self.map.goals.iter().map(|&g| g as i64).collect();
        goals.into_pyarray(py)
    }

    /// Shortest number of moves from every cell to each task's goal, [tasks, cells].
    #[getter]
    fn distances<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        let n = self.map.cells.len();
        let d: Vec<i64> = self
            .fields
            .iter()
            .flat_map(|f| (0..n).map(move |c| f.at(c) as i64))
            .collect();
        Array2::from_shape_vec((self.fields.len(), n), d)
            .expect("one distance per task and cell")
            .into_pyarray(py)
    }

    /// A map never changes: a copy is the map itself (`gymnasium.make` deep-copies its
    /// arguments).
    fn __copy__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    fn __deepcopy__(slf: Py<Self>, _memo: &Bound<'_, PyAny>) -> Py<Self> {
        slf
    }

    /// Pickled as its text and start table.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyAny>,))> {
        let restore = py.import("sef._sef")?.getattr("_map")?;
        Ok((restore, (map_state(py, &self.map)?,)))
    }

    fn __repr__(&self) -> String {
        format!(
            "<sef.Map {:?}: {} x {}, {} cells, {} tasks>",
            self.map.name,
            self.map.width,
            self.map.height,
            self.map.cells.len(),
            self.map.n_tasks()
        )
    }
}

/// A [`Map`] from its pickled state.
#[pyfunction]
pub fn _map(state: &Bound<'_, PyAny>) -> PyResult<Map> {
    guard(|| map_from_state(state).map(Map::of))
}

/// The map file (TOML text) of a generated house: `side` × `side` cells in rooms of 10
/// with two-cell doors, `tasks` goals at room centres (`sef map house SIDE TASKS`).
#[pyfunction]
pub fn house(side: &Bound<'_, PyAny>, tasks: &Bound<'_, PyAny>) -> PyResult<String> {
    guard(|| {
        let (side, tasks) = (whole("house side", side)?, whole("house tasks", tasks)?);
        // The library's ranges and messages; a number no usize holds is outside them, and
        // is refused with the library's message for its nearest one (0) but its own value.
        let sides = sef::env::house::SIDES;
        let Ok(side) = usize::try_from(side) else {
            let range = format!("{}..={}", sides.start(), sides.end());
            return Err(invalid("house side", format!("expected {range} cells, got {side}")));
        };
        let Ok(k) = usize::try_from(tasks) else {
            return Err(match sef::env::house(side, 0) {
                Err(sef::Error::Invalid { what, message }) => {
                    let message = message
                        .strip_suffix("got 0")
                        .map_or(message.clone(), |m| format!("{m}got {tasks}"));
                    invalid(what, message)
                }
                _ => invalid(
                    "house tasks",
                    format!("expected a whole number of at least 1, got {tasks}"),
                ),
            });
        };
        sef::env::house(side, k).or_raise()
    })
}
