use crate::error::IntoPy;
use pixelray_core::registry::Value;
use pixelray_core::render::{Renderer, Settings};
use pixelray_core::tf::{RangeMaxTable, TfPoint, TfTable, TieRule, TransferFunction};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A transfer function ready for rendering: knot list `[(s, r, g, b, a), ...]`, density
/// scale, table size and MOP tie rule (`"smaller"` or `"larger"`).
#[pyclass(name = "TransferFunction", frozen, module = "pixelray._core")]
pub struct PyTransferFunction {
    pub tf: TransferFunction,
    pub table: TfTable,
    pub tie: TieRule,
    pub table_size: usize,
}

#[pymethods]
impl PyTransferFunction {
    #[new]
    #[pyo3(signature = (points, *, density_scale=1.0, table_size=4096, tie="smaller"))]
    fn new(points: Vec<(f32, f32, f32, f32, f32)>, density_scale: f64, table_size: usize, tie: &str) -> PyResult<Self> {
        let pts = points.into_iter().map(|(s, r, g, b, a)| TfPoint { s, rgba: [r, g, b, a] }).collect();
        let tf = TransferFunction::new(pts, density_scale).py_err()?;
        let tie = TieRule::parse(tie).py_err()?;
        if !(256..=65536).contains(&table_size) {
            return Err(crate::error::value_error(format!("table size {table_size} must be 256..65536")));
        }
        let table = tf.table(table_size).py_err()?;
        Ok(PyTransferFunction { tf, table, tie, table_size })
    }
    /// RGBA at each scalar.
    fn eval(&self, s: Vec<f32>) -> Vec<[f32; 4]> {
        s.into_iter().map(|v| self.tf.eval(v)).collect()
    }
    /// Range-max query: RGBA where the maximum opacity on [s1, s2] is reached.
    fn range_max(&self, s1: f32, s2: f32) -> [f32; 4] {
        RangeMaxTable::sparse(self.table.clone(), self.tie).query(s1, s2)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyTransferFunction>()
}

impl PyTransferFunction {
    /// The settings of a render in `mode` with this TF (its tie rule and table size) and
    /// options by name (`Settings::from_options`).
    pub fn settings(&self, mode: &str, mut opts: Vec<(String, Value)>) -> PyResult<Settings> {
        opts.push(("tie".into(), Value::Str(self.tie.name().into())));
        opts.push(("table_px".into(), Value::Int(self.table_size as i64)));
        Settings::from_options(mode, &opts).py_err()
    }
    /// A renderer in `mode` with this TF and keyword options.
    pub fn renderer(&self, mode: &str, opts: Option<&Bound<'_, PyDict>>) -> PyResult<Renderer> {
        let s = self.settings(mode, crate::convert::options(opts)?)?;
        Renderer::with_table(&self.tf, self.table.clone(), s).py_err()
    }
}
