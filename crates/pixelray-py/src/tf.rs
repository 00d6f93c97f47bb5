use crate::error::IntoPy;
use pixelray_core::tf::{RangeMaxTable, TableKind, TfPoint, TfTable, TieRule, TransferFunction};
use pyo3::prelude::*;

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
        let pts = points
            .into_iter()
            .map(|(s, r, g, b, a)| TfPoint { s, rgba: [r, g, b, a] })
            .collect();
        let tf = TransferFunction::new(pts, density_scale).py_err()?;
        let tie = TieRule::parse(tie).py_err()?;
        if !(256..=65536).contains(&table_size) {
            return Err(crate::error::value_error(format!("table size {table_size} must be 256..65536")));
        }
        let table = tf.table(table_size).py_err()?;
        Ok(PyTransferFunction {
            tf,
            table,
            tie,
            table_size,
        })
    }
    /// RGBA at each scalar.
    fn eval(&self, s: Vec<f32>) -> Vec<[f32; 4]> {
        s.into_iter().map(|v| self.tf.eval(v)).collect()
    }
    /// Range-max query: RGBA where the maximum opacity on [s1, s2] is reached.
    fn range_max(&self, s1: f32, s2: f32) -> [f32; 4] {
        RangeMaxTable::sparse(self.table.clone(), self.tie).query(s1, s2)
    }
    /// The same query through a table of another kind (sample, interval, tree, sparse, grid2d).
    fn range_max_with(&self, kind: &str, s1: Vec<f32>, s2: Vec<f32>) -> PyResult<Vec<[f32; 4]>> {
        let t = RangeMaxTable::new(self.table.clone(), self.tie, TableKind::parse(kind).py_err()?).py_err()?;
        Ok(s1.into_iter().zip(s2).map(|(a, b)| t.query(a, b)).collect())
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyTransferFunction>()
}
