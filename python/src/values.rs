//! Python values into sef's: paths, whole numbers, numbers, flags, names, configs (a TOML
//! file or a dict of its keys), and TOML values back into Python. One converter per kind
//! of argument: each checks the argument's type and range and names it in the error
//! (`what: expected ..., got TYPE VALUE`), a wrong type as `sef.InvalidTypeError` (an
//! `InvalidInputError` and a `TypeError`), a value out of range as `InvalidInputError`.

use std::path::PathBuf;

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyBytes, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple, PyType};
use sef::TrainConfig;

use crate::errors::{OrRaise, invalid, wrong_type};

/// What a refused argument was, for messages: its type and repr (`int 3`, `str 'x'`), or
/// `None`.
pub fn given(obj: &Bound<'_, PyAny>) -> String {
    if obj.is_none() {
        return "None".to_string();
    }
    let ty = obj
        .get_type()
        .name()
        .map_or_else(|_| "?".to_string(), |n| n.to_string());
    let mut repr = obj.repr().map_or_else(|_| "?".to_string(), |r| r.to_string());
    if repr.chars().count() > 80 {
        repr = repr.chars().take(77).collect::<String>() + "...";
    }
    format!("{ty} {repr}")
}

/// Argument `what` of the wrong type: `what: expected EXPECTED, got TYPE VALUE`.
pub fn wrong(what: &str, expected: &str, obj: &Bound<'_, PyAny>) -> PyErr {
    wrong_type(what, format!("expected {expected}, got {}", given(obj)))
}

/// Python's or numpy's bool: never a whole number or a number here (`True` as a task, a
/// count or a reward is a mistake), though Python's bool is an int.
fn is_bool(obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    static NUMPY_BOOL: PyOnceLock<Py<PyType>> = PyOnceLock::new();
    if obj.is_exact_instance_of::<PyInt>() || obj.is_exact_instance_of::<PyFloat>() {
        return Ok(false);
    }
    if obj.is_instance_of::<PyBool>() {
        return Ok(true);
    }
    obj.is_instance(NUMPY_BOOL.import(obj.py(), "numpy", "bool_")?)
}

/// A path argument (`str`, `bytes` or `os.PathLike`), refused when empty or not text: runs
/// record their paths in TOML files, which hold only UTF-8 text, as the CLI's `Utf8Path`
/// says.
pub fn path(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<PathBuf> {
    path_of(what, "a path (str or os.PathLike)", obj)
}

/// [`path`], with `expected` saying what else the argument may be.
fn path_of(what: &str, expected: &str, obj: &Bound<'_, PyAny>) -> PyResult<PathBuf> {
    let os = obj.py().import("os")?;
    let path_like = obj.is_instance_of::<PyString>()
        || obj.is_instance_of::<PyBytes>()
        || obj.is_instance(&os.getattr("PathLike")?)?;
    if !path_like {
        return Err(wrong(what, expected, obj));
    }
    // A PathLike whose __fspath__ fails or gives no str or bytes is no path.
    let fspath = os
        .call_method1("fspath", (obj,))
        .map_err(|_| wrong(what, expected, obj))?;
    let text = match fspath.cast::<PyBytes>() {
        Ok(bytes) => std::str::from_utf8(bytes.as_bytes()).ok().map(str::to_string),
        Err(_) => fspath.extract::<String>().ok(),
    };
    let Some(text) = text else {
        return Err(invalid(
            what,
            "not UTF-8; sef writes its paths into TOML files, which hold only UTF-8 text",
        ));
    };
    if text.is_empty() {
        return Err(invalid(what, "an empty path"));
    }
    Ok(PathBuf::from(text))
}

/// A path argument that may also name a file shipped in the package: `module.resolve(obj)`
/// (`sef.maps` for maps, `sef.models` for models) replaces a name by its path; `expected`
/// says what the argument may be.
pub fn shipped(what: &str, module: &str, expected: &str, obj: &Bound<'_, PyAny>) -> PyResult<PathBuf> {
    let resolved = obj.py().import(module)?.call_method1("resolve", (obj,))?;
    path_of(what, expected, &resolved)
}

/// What a map argument may be (`sef.GridWorld`, `sef.replay`, `sef.Map`, ...).
pub const MAP: &str = "a sef.Map, a shipped map's name (sef.maps.NAMES) or a path (str or os.PathLike)";

/// A whole number (int, numpy's integers, anything with `__index__`; not a bool). Its
/// range is the caller's to check, with the real range in the message; one beyond any
/// range here (beyond 128 bits) is refused as such.
pub fn whole(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<i128> {
    if is_bool(obj)? {
        return Err(wrong(what, "a whole number (not a bool)", obj));
    }
    obj.extract().map_err(|e: PyErr| {
        if e.is_instance_of::<pyo3::exceptions::PyOverflowError>(obj.py()) {
            invalid(
                what,
                format!("expected a whole number that fits 64 bits, got {}", given(obj)),
            )
        } else {
            wrong(what, "a whole number", obj)
        }
    })
}

/// A whole number in 0..=2**64-1 (`seed`); narrower ranges are the caller's (or the
/// config's, with the CLI's messages) to check.
pub fn count(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<u64> {
    let n = whole(what, obj)?;
    u64::try_from(n).map_err(|_| {
        let expected = if n < 0 {
            "of at least 0".to_string()
        } else {
            format!("of at most {} (64 bits)", u64::MAX)
        };
        invalid(what, format!("expected a whole number {expected}, got {n}"))
    })
}

/// A training run's seed: a [`count`] that its config (TOML, whose integers are 64-bit
/// signed) can hold.
pub fn run_seed(obj: &Bound<'_, PyAny>) -> PyResult<u64> {
    let n = count("seed", obj)?;
    if n > i64::MAX as u64 {
        return Err(invalid(
            "seed",
            format!(
                "expected a whole number of at most {} (a run's config is TOML, whose integers are 64-bit signed), got {n}",
                i64::MAX
            ),
        ));
    }
    Ok(n)
}

/// An index in 0..n (a task, a cell, an action): `out_of_range(k)` says why another whole
/// number `k` is none (the real range).
pub fn index(
    what: &str,
    obj: &Bound<'_, PyAny>,
    n: usize,
    out_of_range: impl FnOnce(i128) -> String,
) -> PyResult<usize> {
    let k = whole(what, obj)?;
    match usize::try_from(k) {
        Ok(k) if k < n => Ok(k),
        _ => Err(invalid(what, out_of_range(k))),
    }
}

/// A whole number of at least 1 (`copies`, `episodes`), as a `usize`.
pub fn positive(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<usize> {
    match whole(what, obj)? {
        n if n < 1 => Err(invalid(what, format!("expected a whole number of at least 1, got {n}"))),
        n => usize::try_from(n).map_err(|_| {
            invalid(
                what,
                format!("expected a whole number of at most {}, got {n}", usize::MAX),
            )
        }),
    }
}

/// An optional size (`rollouts`, `iterations`, `threads`, ...: each at least 1), as a
/// `usize`. A negative one is refused here; 0 is left to the config's check, whose message
/// the CLI's `--rollouts 0` and this give alike.
pub fn size(what: &str, obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<usize>> {
    obj.map(|o| match whole(what, o)? {
        n if n < 0 => Err(invalid(what, format!("expected a whole number of at least 1, got {n}"))),
        n => usize::try_from(n).map_err(|_| {
            invalid(
                what,
                format!("expected a whole number of at most {}, got {n}", usize::MAX),
            )
        }),
    })
    .transpose()
}

/// A number (int, float, numpy's numbers; not a bool), as an f64.
pub fn number(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<f64> {
    if is_bool(obj)? || obj.is_instance_of::<PyString>() || obj.is_instance_of::<PyBytes>() {
        return Err(wrong(what, "a number", obj));
    }
    obj.extract().map_err(|_| wrong(what, "a number", obj))
}

/// A flag (`force`, `greedy`, ...): True or False (numpy's bools too); None, when the
/// binding's signature has None stand for its default, is the caller's to map.
pub fn flag(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    if !is_bool(obj)? {
        return Err(wrong(what, "True or False", obj));
    }
    obj.is_truthy()
}

/// A text argument (a map's text, its origin), `expected` saying what it is.
pub fn text(what: &str, expected: &str, obj: &Bound<'_, PyAny>) -> PyResult<String> {
    if !obj.is_instance_of::<PyString>() {
        return Err(wrong(what, expected, obj));
    }
    obj.extract()
        .map_err(|_| invalid(what, "not UTF-8 text (a lone surrogate)"))
}

/// A value named as in a config file (`method = "z"`, `backend = "flex"`, ...): a str, with
/// serde's message for a name that is not one of them.
pub fn name<T: serde::de::DeserializeOwned>(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<T> {
    let from = |text: &str| -> Result<T, String> {
        toml::Value::String(text.to_string())
            .try_into()
            .map_err(|e: toml::de::Error| e.message().trim().to_string())
    };
    if !obj.is_instance_of::<PyString>() {
        // serde lists the names in its refusal of one that is none of them.
        let names = from("")
            .err()
            .and_then(|m| m.split_once(", expected ").map(|(_, n)| n.to_string()));
        let expected = names.map_or_else(|| "a str".to_string(), |n| format!("a str, {n}"));
        return Err(wrong(what, &expected, obj));
    }
    let given = text(what, "a str", obj)?;
    from(&given).map_err(|m| {
        // serde's "unknown variant `x`, expected one of ...", in sef's words.
        match m.split_once(", expected ") {
            Some((_, names)) => invalid(what, format!("expected {names}, got '{given}'")),
            None => invalid(what, m),
        }
    })
}

/// A training config: the defaults (None), a TOML file (a path), or a dict of the same
/// keys, read by the same rules (unknown keys and wrong types named).
/// The default map, `configs/maps/map1.toml`, is relative to the working folder: outside
/// a clone, the copy shipped in the package (`sef.maps.DEFAULT`) stands in for it.
pub fn config(obj: Option<&Bound<'_, PyAny>>) -> PyResult<TrainConfig> {
    let mut c: TrainConfig = match obj {
        None => TrainConfig::default(),
        Some(d) => match d.cast::<PyDict>() {
            Ok(dict) => config_of_dict(dict)?,
            Err(_) => {
                let file = path_of(
                    "config",
                    "a TOML file's path (str or os.PathLike) or a dict of its keys",
                    d,
                )?;
                TrainConfig::load(&file).or_raise()?
            }
        },
    };
    if c.map == TrainConfig::default().map && !c.map.exists() {
        let shipped = Python::attach(|py| -> PyResult<PathBuf> {
            let maps = py.import("sef.maps")?;
            path("map", &maps.call_method1("path", (maps.getattr("DEFAULT")?,))?)
        })?;
        c.map = shipped;
    }
    Ok(c)
}

/// A config given as a dict of its keys. A value that does not read is named by its key
/// (`config["gamma"]`, `config["hidden"][0]`): serde's message for the whole table does
/// not say where, so each key is read alone to find it.
fn config_of_dict(dict: &Bound<'_, PyDict>) -> PyResult<TrainConfig> {
    let toml::Value::Table(table) = toml_value("config", dict.as_any())? else {
        unreachable!("a dict is a table")
    };
    let read = |key: &str, value: &toml::Value| -> Result<TrainConfig, toml::de::Error> {
        toml::Value::Table(toml::Table::from_iter([(key.to_string(), value.clone())])).try_into()
    };
    let e = match toml::Value::Table(table.clone()).try_into::<TrainConfig>() {
        Ok(c) => return Ok(c),
        Err(e) => e,
    };
    for (key, value) in &table {
        let Err(alone) = read(key, value) else { continue };
        if alone.message().starts_with("unknown field") {
            break;
        }
        let obj = dict.get_item(key)?.expect("a key of the dict");
        if let toml::Value::Array(items) = value {
            for (i, item) in items.iter().enumerate() {
                if let Err(e) = read(key, &toml::Value::Array(vec![item.clone()])) {
                    return Err(bad_value(&format!("config[{key:?}][{i}]"), &e, &obj.get_item(i)?));
                }
            }
        }
        return Err(bad_value(&format!("config[{key:?}]"), &alone, &obj));
    }
    Err(sef::Error::toml("config", "bad config", "", &e)).or_raise()
}

/// serde's refusal of config value `obj` (named `what`) in Python's words: `expected a
/// number, got str 'x'` for its `invalid type: string "x", expected f32`.
fn bad_value(what: &str, e: &toml::de::Error, obj: &Bound<'_, PyAny>) -> PyErr {
    let message = e.message().trim();
    let (kind, expected) = match message.split_once(", expected ") {
        Some((kind, expected)) if kind.starts_with("invalid type") || kind.starts_with("invalid value") => {
            (kind, expected)
        }
        _ => return invalid(what, message),
    };
    let expected = match expected {
        "f32" | "f64" => "a number",
        "u8" | "u16" | "u32" | "u64" | "usize" => "a whole number of at least 0",
        "i8" | "i16" | "i32" | "i64" | "isize" => "a whole number",
        "a boolean" => "True or False",
        "a sequence" => "a list",
        "a string" => "a str",
        "path string" => "a path (str or os.PathLike)",
        other => other,
    };
    let message = format!("expected {expected}, got {}", given(obj));
    if kind.starts_with("invalid type") {
        wrong_type(what, message)
    } else {
        invalid(what, message)
    }
}

/// A Python value as a TOML value; `what` names it in errors. A dict's `None` values are
/// left out, as an absent key (TOML has no null).
fn toml_value(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if is_bool(obj)? {
        return Ok(toml::Value::Boolean(obj.is_truthy()?));
    }
    if obj.is_instance_of::<PyInt>() {
        return obj
            .extract::<i64>()
            .map(toml::Value::Integer)
            .map_err(|_| invalid(what, format!("{obj} does not fit a TOML integer (64 bits)")));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(obj.extract()?));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(obj.extract()?));
    }
    if let Ok(dict) = obj.cast::<PyDict>() {
        let mut table = toml::Table::new();
        for (key, value) in dict.iter() {
            if !key.is_instance_of::<PyString>() {
                return Err(wrong(what, "a dict with str keys", &key));
            }
            let key: String = key.extract()?;
            if !value.is_none() {
                let v = toml_value(&format!("{what}[{key:?}]"), &value)?;
                table.insert(key, v);
            }
        }
        return Ok(toml::Value::Table(table));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<PyAny>> = obj.extract()?;
        return items
            .iter()
            .enumerate()
            .map(|(i, v)| toml_value(&format!("{what}[{i}]"), v))
            .collect::<PyResult<_>>()
            .map(toml::Value::Array);
    }
    let os = obj.py().import("os")?;
    if obj.is_instance(&os.getattr("PathLike")?)? {
        return Ok(toml::Value::String(path(what, obj)?.display().to_string()));
    }
    // numpy's scalars and other numbers: integers first (`__index__`), then floats.
    if let Ok(i) = obj.extract::<i64>() {
        return Ok(toml::Value::Integer(i));
    }
    if let Ok(f) = obj.extract::<f64>() {
        return Ok(toml::Value::Float(f));
    }
    Err(wrong(what, "a config value (bool, int, float, str, list or dict)", obj))
}

/// A TOML value as the Python value it reads as.
pub fn python<'py>(py: Python<'py>, value: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::Boolean(b) => b.into_pyobject(py)?.to_owned().into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(items) => {
            let list = PyList::empty(py);
            for v in items {
                list.append(python(py, v)?)?;
            }
            list.into_any()
        }
        toml::Value::Table(table) => {
            let dict = PyDict::new(py);
            for (k, v) in table {
                dict.set_item(k, python(py, v)?)?;
            }
            dict.into_any()
        }
    })
}

/// A config as a dict of its keys, as its `config.toml` holds them (f32 values widened to
/// f64, `clip = 0.20000000298023224`: given back to `sef.train`, they are the same f32).
pub fn config_dict<'py>(py: Python<'py>, config: &TrainConfig) -> PyResult<Bound<'py, PyAny>> {
    python(py, &toml::Value::try_from(config).expect("configs serialize"))
}
