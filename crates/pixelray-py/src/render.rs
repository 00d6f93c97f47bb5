use crate::convert::{knots_from, options};
use crate::error::{value_error, IntoPy};
use crate::tf::PyTransferFunction;
use numpy::{
    IntoPyArray, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyReadwriteArray3, PyUntypedArrayMethods,
};
use pixelray_core::pri::{LsPri, MmPri, RlsPri};
use pixelray_core::render::{Renderer, ViewSample};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A spline PRI's codes as a store holds them: counts `(N, N)`, depth codes, scalar codes.
type Codes<'py> = (PyReadonlyArray2<'py, u32>, Bound<'py, PyAny>, Bound<'py, PyAny>);

/// An MM-PRI `(N, N, 2)`.
fn mm_of(mm: &PyReadonlyArray3<'_, f32>) -> PyResult<MmPri> {
    let sh = mm.shape();
    if sh[0] != sh[1] || sh[2] != 2 {
        return Err(value_error("mm must have shape (N, N, 2)"));
    }
    let values: Vec<[f32; 2]> = match mm.as_slice() {
        Ok(v) => v.as_chunks::<2>().0.to_vec(),
        Err(_) => mm.as_array().iter().copied().collect::<Vec<f32>>().as_chunks::<2>().0.to_vec(),
    };
    Ok(MmPri { image_px: sh[0], values })
}

/// One view sample's PRIs held in Rust (`pixelray_core::render::ViewSample`), so that a TF
/// edit only rebuilds tables and renders. `mm` `(N, N, 2)`; optionally `ls_counts` `(N, N)`
/// with tile-major `ls_knots` `(K, 2)` and the RLS-PRI; `levels`: every scalar is a multiple
/// of 1 / (levels − 1) (8-bit stores: 256).
#[pyclass(name = "ViewSample", frozen, module = "pixelray._core")]
pub struct PyViewSample {
    pub inner: ViewSample,
}

#[pymethods]
impl PyViewSample {
    #[new]
    #[pyo3(signature = (mm, *, ls_counts=None, ls_knots=None, rls_counts=None, rls_knots=None, rls_run_start=None, tile_px=64, diameter=1.0, levels=None))]
    fn new(
        py: Python<'_>, mm: PyReadonlyArray3<'_, f32>, ls_counts: Option<PyReadonlyArray2<'_, u32>>,
        ls_knots: Option<PyReadonlyArray2<'_, f32>>, rls_counts: Option<PyReadonlyArray2<'_, u32>>,
        rls_knots: Option<PyReadonlyArray2<'_, f32>>, rls_run_start: Option<PyReadonlyArray1<'_, u8>>, tile_px: usize, diameter: f64,
        levels: Option<usize>,
    ) -> PyResult<Self> {
        let mm = mm_of(&mm)?;
        let n = mm.image_px;
        let pri = |c: PyReadonlyArray2<'_, u32>, k: PyReadonlyArray2<'_, f32>| -> PyResult<LsPri> {
            if c.shape() != [n, n] {
                return Err(value_error(format!("knot counts must have shape ({n}, {n})")));
            }
            let counts = match c.as_slice() {
                Ok(v) => v.to_vec(),
                Err(_) => c.as_array().iter().copied().collect(),
            };
            LsPri::new(n, tile_px, counts, knots_from(&k)?).py_err()
        };
        let ls = match (ls_counts, ls_knots) {
            (Some(c), Some(k)) => Some(pri(c, k)?),
            (None, None) => None,
            _ => return Err(value_error("give both ls_counts and ls_knots")),
        };
        let rls = match (rls_counts, rls_knots, rls_run_start) {
            (Some(c), Some(k), Some(r)) => Some(RlsPri::from_runs(pri(c, k)?, r.as_array().to_vec())),
            (None, None, None) => None,
            _ => return Err(value_error("give all of rls_counts, rls_knots and rls_run_start")),
        };
        Ok(PyViewSample { inner: crate::threads::detach(py, || ViewSample::new(mm, ls, rls, diameter, levels)).py_err()? })
    }

    /// The same sample from a store's codes, decoded in the core without the knots passing
    /// through Python: `mm`, then per spline PRI its knot counts `(N, N)` (row-major), depth
    /// codes and scalar codes (`pixelray_core::quant::decode_knots`, in the tile-major order
    /// the store holds them), `rls_run_start` with the RLS-PRI. With `antipode`, the sample of
    /// the antipodal view (`pixelray_core::pri::antipode_mm` / `antipode_ls`: the image mirrored
    /// left to right, each spline reversed); its RLS-PRI is derived from its LS-PRI.
    #[staticmethod]
    /// `ls_refine`: the LS-PRI's refinement layer (store format 4, `ls` then its base layer):
    /// the spline is the two layers merged (`pixelray_core::pri::layers::merge_layers`).
    #[pyo3(signature = (mm, *, ls=None, ls_refine=None, rls=None, rls_run_start=None, tile_px, diameter, quantum, scalar_bits, antipode=false))]
    #[allow(clippy::too_many_arguments)]
    fn from_codes<'py>(
        py: Python<'py>, mm: PyReadonlyArray3<'py, f32>, ls: Option<Codes<'py>>, ls_refine: Option<Codes<'py>>, rls: Option<Codes<'py>>,
        rls_run_start: Option<PyReadonlyArray1<'py, u8>>, tile_px: usize, diameter: f64, quantum: f64, scalar_bits: u32, antipode: bool,
    ) -> PyResult<Self> {
        if antipode && rls.is_some() {
            return Err(value_error("an antipodal sample derives its RLS-PRI from its LS-PRI: give no rls"));
        }
        let mm = mm_of(&mm)?;
        let n = mm.image_px;
        if tile_px == 0 {
            return Err(value_error("tile size must be positive"));
        }
        let order = pixelray_core::pri::tile_order(n, tile_px);
        let lists = |(c, d, s): &Codes<'py>| -> PyResult<(Vec<u32>, Vec<u32>, Vec<pixelray_core::spline::Knot>)> {
            if c.shape() != [n, n] {
                return Err(value_error(format!("knot counts must have shape ({n}, {n})")));
            }
            let counts: Vec<u32> = c.as_array().iter().copied().collect();
            let in_order: Vec<u32> = order.iter().map(|&p| counts[p as usize]).collect();
            let knots = crate::convert::knots_of_codes(py, d, s, &in_order, quantum, scalar_bits)?;
            Ok((counts, in_order, knots))
        };
        let pri = |c: Codes<'py>| -> PyResult<LsPri> {
            let (counts, _, knots) = lists(&c)?;
            LsPri::new(n, tile_px, counts, knots).py_err()
        };
        let ls = match (ls, ls_refine) {
            (Some(b), Some(r)) => {
                let ((bc, bo, bk), (rc, ro, rk)) = (lists(&b)?, lists(&r)?);
                let knots = crate::threads::detach(py, || pixelray_core::pri::layers::merge_layers(&bk, &bo, &rk, &ro)).py_err()?;
                let counts = bc.iter().zip(&rc).map(|(&a, &b)| a + b).collect();
                Some(LsPri::new(n, tile_px, counts, knots).py_err()?)
            }
            (b, None) => b.map(pri).transpose()?,
            (None, Some(_)) => return Err(value_error("a refinement layer needs its base layer (ls)")),
        };
        let rls = match (rls, rls_run_start) {
            (Some(c), Some(r)) => Some(RlsPri::from_runs(pri(c)?, r.as_array().to_vec())),
            (None, None) => None,
            _ => return Err(value_error("give both rls and rls_run_start")),
        };
        let levels = Some(1usize << scalar_bits);
        let inner = crate::threads::detach(py, || {
            let (mm, ls) = if antipode {
                (pixelray_core::pri::antipode_mm(&mm), ls.map(|l| pixelray_core::pri::antipode_ls(&l, diameter as f32)))
            } else {
                (mm, ls)
            };
            ViewSample::new(mm, ls, rls, diameter, levels)
        })
        .py_err()?;
        Ok(PyViewSample { inner })
    }

    /// Render in `mode` with `tf` and render options (`pixelray._core.registry()`'s
    /// `defaults.render`); premultiplied RGBA `(N, N, 4)` float32, or into `out` when given:
    /// float32, or uint8 (each channel `round(clamp(v, 0, 1) · 255)`).
    #[pyo3(signature = (mode, tf, *, out=None, **opts))]
    fn render<'py>(
        &self, py: Python<'py>, mode: &str, tf: &PyTransferFunction, out: Option<Bound<'py, PyAny>>, opts: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let mut o = options(opts)?;
        if o.iter().any(|(k, _)| k == "levels") {
            return Err(value_error("levels belong to the view sample (ViewSample(..., levels=...)), not to a render"));
        }
        o.extend(self.inner.levels.map(|l| ("levels".to_string(), pixelray_core::registry::Value::Int(l as i64))));
        let s = tf.settings(mode, o)?;
        let n = self.inner.mm.image_px;
        let sample = &self.inner;
        // The renderer's tables and, where it reads one, the RLS-PRI (derived once if the
        // sample has none), made with the GIL released.
        let r = |f: &mut dyn FnMut(&Renderer, &pixelray_core::render::PriView) -> pixelray_core::Result<()>| {
            let r = Renderer::with_table(&tf.tf, tf.table.clone(), s.clone())?;
            f(&r, &sample.view_for(r.reads_rls()))
        };
        let Some(o) = out else {
            let mut img = None;
            crate::threads::detach(py, || r(&mut |r, v| r.render(v).map(|i| img = Some(i)))).py_err()?;
            let img = img.expect("rendered");
            return Ok(img.into_flattened().into_pyarray(py).reshape([n, n, 4])?.into_any());
        };
        // Render into the caller's image (an interactive viewer keeps one): float32, or uint8
        // as a viewer displays it.
        if let Some(mut rw) = image_of::<f32>(&o, n)? {
            let px = pixels(&mut rw)?;
            crate::threads::detach(py, || r(&mut |r, v| r.render_into(v, px))).py_err()?;
        } else if let Some(mut rw) = image_of::<u8>(&o, n)? {
            let px = pixels(&mut rw)?;
            crate::threads::detach(py, || r(&mut |r, v| r.render_into_rgba8(v, px))).py_err()?;
        } else {
            return Err(value_error("out must be a float32 or uint8 array of shape (N, N, 4)"));
        }
        Ok(o)
    }
}

/// `o` as a writable `(n, n, 4)` array of `T`, if it is an array of `T`.
fn image_of<'py, T: numpy::Element>(o: &Bound<'py, PyAny>, n: usize) -> PyResult<Option<PyReadwriteArray3<'py, T>>> {
    let Ok(a) = o.cast::<PyArray3<T>>() else {
        return Ok(None);
    };
    if a.shape() != [n, n, 4] {
        return Err(value_error(format!("out must have shape ({n}, {n}, 4)")));
    }
    Ok(Some(a.try_readwrite().map_err(|_| value_error("out must be writable and not borrowed"))?))
}

/// The pixels of an image from [`image_of`] (it must be C-contiguous).
fn pixels<'a, T: numpy::Element>(rw: &'a mut PyReadwriteArray3<'_, T>) -> PyResult<&'a mut [[T; 4]]> {
    let flat = rw.as_slice_mut().map_err(|_| value_error("out must be C-contiguous"))?;
    Ok(flat.as_chunks_mut::<4>().0)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyViewSample>()
}
