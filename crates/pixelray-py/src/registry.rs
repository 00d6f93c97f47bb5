//! `registry()`: the core's registry as plain Python values (`pixelray_core::registry`).

use pixelray_core::registry::{registry as core_registry, Value};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

fn value<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Int(i) => i.into_pyobject(py)?.into_any(),
        Value::Float(f) => f.into_pyobject(py)?.into_any(),
        Value::Str(s) => s.into_pyobject(py)?.into_any(),
        Value::Floats(f) => PyList::new(py, f)?.into_any(),
    })
}

/// Every name and default the languages share: `{modes: [{name, reads}], simplifiers,
/// samplings, integrators, tf_forms, tie_rules, defaults: {render: {...}, build: {...}}}`.
#[pyfunction]
fn registry(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let r = core_registry();
    let d = PyDict::new(py);
    let modes = PyList::empty(py);
    for m in &r.modes {
        let e = PyDict::new(py);
        e.set_item("name", m.name)?;
        e.set_item("reads", m.reads)?;
        modes.append(e)?;
    }
    d.set_item("modes", modes)?;
    d.set_item("simplifiers", &r.simplifiers)?;
    d.set_item("samplings", &r.samplings)?;
    d.set_item("integrators", &r.integrators)?;
    d.set_item("tf_forms", &r.tf_forms)?;
    d.set_item("tie_rules", &r.tie_rules)?;
    let defaults = PyDict::new(py);
    for (group, items) in [("render", &r.render), ("build", &r.build)] {
        let g = PyDict::new(py);
        for (k, v) in items {
            g.set_item(k, value(py, v)?)?;
        }
        defaults.set_item(group, g)?;
    }
    d.set_item("defaults", defaults)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(registry, m)?)
}
