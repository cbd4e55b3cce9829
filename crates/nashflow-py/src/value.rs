//! Python values as TOML values: what `Scenario.set` and `Scenario.from_dict` accept (bool,
//! int, float, str, lists and tuples of them, numpy arrays and scalars, dicts with string
//! keys), bounded in nesting.

use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

/// The deepest nesting of lists and dicts converted (a scenario has at most 5 levels).
const MAX_DEPTH: usize = 32;

/// `value` as a TOML value; `path` names it in errors.
pub fn to_toml(value: &Bound<'_, PyAny>, path: &str) -> PyResult<toml::Value> {
    convert(value, path, 0)
}

/// `dict` as a TOML table.
pub fn to_table(dict: &Bound<'_, PyDict>, path: &str) -> PyResult<toml::Table> {
    table(dict, path, 0)
}

fn convert(value: &Bound<'_, PyAny>, path: &str, depth: usize) -> PyResult<toml::Value> {
    if depth > MAX_DEPTH {
        return Err(PyValueError::new_err(format!(
            "{path}: nested deeper than {MAX_DEPTH} levels"
        )));
    }
    if value.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(value.extract()?));
    }
    if value.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(value.extract()?));
    }
    if value.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(value.extract()?));
    }
    if value.is_instance_of::<PyInt>() {
        return value
            .extract::<i64>()
            .map(toml::Value::Integer)
            .map_err(|_| {
                PyValueError::new_err(format!("{path}: the integer does not fit in 64 bits"))
            });
    }
    if let Ok(dict) = value.cast::<PyDict>() {
        return table(dict, path, depth).map(toml::Value::Table);
    }
    if value.is_instance_of::<PyList>() || value.is_instance_of::<PyTuple>() {
        let mut items = Vec::new();
        for (i, item) in value.try_iter()?.enumerate() {
            items.push(convert(&item?, &format!("{path}[{}]", i + 1), depth + 1)?);
        }
        return Ok(toml::Value::Array(items));
    }
    // numpy arrays and scalars (and anything else that says what it is in plain Python)
    if value.hasattr("tolist")? {
        let plain = value.call_method0("tolist")?;
        if !plain.is(value) {
            return convert(&plain, path, depth + 1);
        }
    }
    Err(PyTypeError::new_err(format!(
        "{path}: cannot be written in a scenario: {} (expected bool, int, float, str, list or dict)",
        value.get_type().name()?
    )))
}

fn table(dict: &Bound<'_, PyDict>, path: &str, depth: usize) -> PyResult<toml::Table> {
    let mut table = toml::Table::new();
    for (k, v) in dict.iter() {
        let key: String = k.extract().map_err(|_| {
            PyTypeError::new_err(format!("{path}: every key must be a str, not {k:?}"))
        })?;
        let here = if path.is_empty() {
            key.clone()
        } else {
            format!("{path}.{key}")
        };
        if v.is_none() {
            continue; // None is an absent key, as in a TOML file that does not write it
        }
        table.insert(key, convert(&v, &here, depth + 1)?);
    }
    Ok(table)
}
