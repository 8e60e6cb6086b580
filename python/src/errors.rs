//! sef's errors as Python exceptions, and panics caught at the boundary.
//!
//! The exception classes live in Python (`sef/errors.py`), where a class can derive from
//! both `SefError` and the built-in exception a Python user expects (`ValueError`,
//! `FileNotFoundError`, ...); they are looked up once, on first use.

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind};

use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyType;

/// One of the classes of `sef.errors`, by name.
fn class<'py>(py: Python<'py>, cell: &'static PyOnceLock<Py<PyType>>, name: &str) -> PyResult<Bound<'py, PyType>> {
    cell.import(py, "sef.errors", name).cloned()
}

static INVALID: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static WRONG_TYPE: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static MISSING: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static FILE: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static BUSY: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static NUMERICAL: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static INTERNAL: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// The Python exception of a sef error, with the message the CLI prints after `error: `
/// (`interrupted: ...` as a `KeyboardInterrupt`).
pub fn err(e: sef::Error) -> PyErr {
    Python::attach(|py| {
        let (cell, name) = match &e {
            sef::Error::Interrupted(_) => return PyKeyboardInterrupt::new_err(e.to_string()),
            sef::Error::Invalid { .. } => (&INVALID, "InvalidInputError"),
            sef::Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
                (&MISSING, "MissingFileError")
            }
            sef::Error::Io { .. } => (&FILE, "FileError"),
            sef::Error::Busy(_) => (&BUSY, "BusyError"),
            sef::Error::Numerical(_) => (&NUMERICAL, "NumericalError"),
        };
        match class(py, cell, name) {
            Ok(ty) => PyErr::from_type(ty, (e.to_string(),)),
            Err(lookup) => lookup,
        }
    })
}

/// Bad input to a binding's argument `what` (an `InvalidInputError`, a `ValueError`).
pub fn invalid(what: impl Into<String>, message: impl Into<String>) -> PyErr {
    err(sef::Error::invalid(what, message))
}

/// An argument `what` of the wrong type: a `sef.InvalidTypeError`, both an
/// `InvalidInputError` and a `TypeError` (docs/python.md: wrong types raise `TypeError`).
pub fn wrong_type(what: &str, message: impl std::fmt::Display) -> PyErr {
    Python::attach(|py| match class(py, &WRONG_TYPE, "InvalidTypeError") {
        Ok(ty) => PyErr::from_type(ty, (format!("{what}: {message}"),)),
        Err(lookup) => lookup,
    })
}

/// A panic caught at the boundary, as `sef.InternalError`: a bug, never the user's input.
pub fn internal(payload: Box<dyn Any + Send>) -> PyErr {
    let what = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".to_string());
    Python::attach(|py| match class(py, &INTERNAL, "InternalError") {
        Ok(ty) => PyErr::from_type(
            ty,
            (format!("internal error (a bug in sef, please report it): {what}"),),
        ),
        Err(lookup) => lookup,
    })
}

/// Runs `f`, a binding's body, turning a panic into [`internal`]: whatever a user passes, the
/// interpreter gets an exception it can catch as `Exception`.
pub fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|payload| Err(internal(payload)))
}

/// `Result::map_err(err)` for sef's results.
pub trait OrRaise<T> {
    fn or_raise(self) -> PyResult<T>;
}

impl<T> OrRaise<T> for sef::Result<T> {
    fn or_raise(self) -> PyResult<T> {
        self.map_err(err)
    }
}
