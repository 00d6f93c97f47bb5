//! `registry()`: the core's registry (`pixelray_core::registry`) as plain Python values, read
//! from the JSON every language reads.

use pyo3::prelude::*;

/// Every name and default the languages share: `{modes: [{name, reads}], simplifiers,
/// samplings, integrators, tf_forms, tie_rules, defaults: {render: {...}, build: {...}}}`.
#[pyfunction]
fn registry(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    py.import("json")?.call_method1("loads", (pixelray_core::registry::registry().to_json(),))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(registry, m)?)
}
