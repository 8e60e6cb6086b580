//! `sef._sef`: the Python extension of the sef library. The Python package `sef`
//! (python/sef/) re-exports it and adds the Gymnasium environments. Nothing is computed
//! here: the environments step through `sef::env::grid`, training is `sef::Run`,
//! evaluation `sef::evaluate`; this crate converts values and errors, and runs long work
//! off the Python thread ([`background`]).

mod background;
mod episodes;
mod errors;
mod map;
mod run;
mod settings;
mod training;
mod values;
mod vector;
mod world;

use pyo3::prelude::*;

// The CLI's allocator, for the same speed (src/cpu.rs): for this extension's own
// allocations only; Python's are its own.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[pymodule]
fn _sef(m: &Bound<'_, PyModule>) -> PyResult<()> {
    sef::cpu::keep_freed_pages();
    m.add_class::<map::Map>()?;
    m.add_class::<run::Run>()?;
    m.add_class::<world::TaskWorld>()?;
    m.add_class::<vector::VectorWorld>()?;
    m.add_function(wrap_pyfunction!(training::train, m)?)?;
    m.add_function(wrap_pyfunction!(training::resume, m)?)?;
    m.add_function(wrap_pyfunction!(training::load, m)?)?;
    m.add_function(wrap_pyfunction!(map::house, m)?)?;
    m.add_function(wrap_pyfunction!(world::replay, m)?)?;
    // What pickled maps and environments are rebuilt by.
    m.add_function(wrap_pyfunction!(map::_map, m)?)?;
    m.add_function(wrap_pyfunction!(world::_task_world, m)?)?;
    // The check of a seed argument, for the Python environments.
    m.add_function(wrap_pyfunction!(world::_seed, m)?)?;
    m.add_function(wrap_pyfunction!(vector::_vector_world, m)?)?;
    // The package's version is this crate's (pyproject.toml takes it from Cargo.toml).
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // An episode's action limit when nothing sets it (the registered ids' time limit).
    m.add("DEFAULT_MAX_STEPS", sef::TrainConfig::default().max_steps)?;
    // The actions as (dx, dy), y down the rows, in sef's order (the authors'): up, up-left,
    // left, down-left, down, down-right, right, up-right.
    m.add("ACTIONS", sef::env::ACTIONS.to_vec())?;
    Ok(())
}
