use crate::error::{value_error, IntoPy};
use crate::spline::knots_from;
use crate::tf::PyTransferFunction;
use numpy::{IntoPyArray, PyArray3, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pixelray_core::pri::{LsPri, MmPri};
use pixelray_core::render::{self, Mode};
use pyo3::prelude::*;

/// Render a view sample on the CPU reference. MM modes take `mm` `(N, N, 2)`; LS modes take
/// `ls_counts` `(N, N)` and tile-major `ls_knots` `(K, 2)`. Returns premultiplied RGBA
/// `(N, N, 4)` float32.
#[pyfunction]
#[pyo3(signature = (mode, tf, *, mm=None, ls_counts=None, ls_knots=None, tile_px=64))]
fn render_view<'py>(
    py: Python<'py>,
    mode: &str,
    tf: &PyTransferFunction,
    mm: Option<PyReadonlyArray3<'_, f32>>,
    ls_counts: Option<PyReadonlyArray2<'_, u32>>,
    ls_knots: Option<PyReadonlyArray2<'_, f32>>,
    tile_px: usize,
) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let mode = Mode::parse(mode).py_err()?;
    let (img, n) = if mode.uses_mm() {
        let mm = mm.ok_or_else(|| value_error(format!("mode {} needs the MM-PRI", mode.name())))?;
        let s = mm.shape();
        if s[0] != s[1] || s[2] != 2 {
            return Err(value_error("mm must have shape (N, N, 2)"));
        }
        let values: Vec<[f32; 2]> = mm
            .as_array()
            .as_standard_layout()
            .as_slice()
            .unwrap()
            .chunks(2)
            .map(|c| [c[0], c[1]])
            .collect();
        let m = MmPri { image_px: s[0], values };
        let rm = &tf.rm;
        let img = py.detach(|| match mode {
            Mode::Mip => render::mip(&m, rm),
            _ => render::mop(&m, rm),
        });
        (img, s[0])
    } else {
        let c = ls_counts.ok_or_else(|| value_error(format!("mode {} needs the LS-PRI counts", mode.name())))?;
        let k = ls_knots.ok_or_else(|| value_error(format!("mode {} needs the LS-PRI knots", mode.name())))?;
        let s = c.shape();
        if s[0] != s[1] {
            return Err(value_error("ls_counts must be square (N, N)"));
        }
        let counts: Vec<u32> = c.as_array().iter().copied().collect();
        let ls = LsPri::new(s[0], tile_px, counts, knots_from(&k)?).py_err()?;
        let rm = &tf.rm;
        (py.detach(|| render::emission_absorption(&ls, rm)), s[0])
    };
    let flat: Vec<f32> = img.into_iter().flatten().collect();
    flat.into_pyarray(py).reshape([n, n, 4])
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(render_view, m)?)
}
