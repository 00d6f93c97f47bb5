use crate::error::{value_error, IntoPy};
use crate::spline::knots_from;
use crate::tf::PyTransferFunction;
use numpy::{
    IntoPyArray, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyReadwriteArray3, PyUntypedArrayMethods,
};
use pixelray_core::pri::{LsPri, MmPri, RlsPri};
use pixelray_core::render::{DepthFunction, Integrator, Mode, Renderer, Settings, TfForm, ViewSample};
use pyo3::prelude::*;

/// A depth function from its kind and numbers: `ramp` (near, far), `exponential` (density)
/// or `spline` (u0, d0, u1, d1, ...).
pub fn depth_from(kind: &str, p: &[f32]) -> PyResult<DepthFunction> {
    let d = match (kind, p.len()) {
        ("ramp", 2) => DepthFunction::Ramp { near: p[0], far: p[1] },
        ("exponential", 1) => DepthFunction::Exponential { density: p[0] },
        ("spline", n) if n >= 2 && n % 2 == 0 => DepthFunction::Spline(p.chunks(2).map(|c| (c[0], c[1])).collect()),
        _ => {
            return Err(value_error(format!(
                "depth function '{kind}' with {} numbers (expected ramp: near, far; exponential: density; spline: u, d pairs)",
                p.len()
            )))
        }
    };
    d.check().py_err()?;
    Ok(d)
}

/// Render options as the bindings take them, each `None` for the core's default
/// (`Settings::new`, the registry's `defaults.render`).
#[derive(Default)]
pub struct Options {
    pub depth_kind: Option<String>,
    pub depth_params: Option<Vec<f32>>,
    pub lmip_threshold: Option<f32>,
    pub lmip_prominence: Option<f32>,
    pub integrator: Option<String>,
    pub dsmip_tf: Option<String>,
    pub preint_px: Option<usize>,
    pub preint_length: Option<f64>,
    pub riemann_step: Option<f64>,
    pub use_rls: Option<bool>,
    pub levels: Option<usize>,
}

impl Options {
    /// The settings of a render in `mode` with `tf`: the core's defaults, then these options.
    pub fn settings(self, mode: &str, tf: &PyTransferFunction) -> PyResult<Settings> {
        let mut s = Settings::new(Mode::parse(mode).py_err()?);
        s.tie = tf.tie;
        s.table_px = tf.table_size;
        if self.depth_kind.is_some() || self.depth_params.is_some() {
            let (kind, params) = s.depth.kind_params();
            s.depth = depth_from(self.depth_kind.as_deref().unwrap_or(kind), &self.depth_params.unwrap_or(params))?;
        }
        if let Some(v) = self.lmip_threshold {
            s.lmip_threshold = v;
        }
        if let Some(v) = self.lmip_prominence {
            s.lmip_prominence = v;
        }
        if let Some(v) = self.integrator {
            s.integrator = Integrator::parse(&v).py_err()?;
        }
        if let Some(v) = self.dsmip_tf {
            s.dsmip_tf = TfForm::parse(&v).py_err()?;
        }
        s.preint_px = self.preint_px.unwrap_or(s.preint_px);
        s.preint_length = self.preint_length.or(s.preint_length);
        s.riemann_step = self.riemann_step.unwrap_or(s.riemann_step);
        s.use_rls = self.use_rls.unwrap_or(s.use_rls);
        s.levels = self.levels.or(s.levels);
        Ok(s)
    }
}

/// Render settings from keyword options: `depth_kind`, `depth_params`, `lmip_threshold`,
/// `lmip_prominence`, `integrator`, `dsmip_tf`, `preint_px`, `preint_length`, `riemann_step`,
/// `use_rls`, `levels` (unknown keys are errors).
pub fn settings_from_options(mode: &str, tf: &PyTransferFunction, opts: Option<&Bound<'_, pyo3::types::PyDict>>) -> PyResult<Settings> {
    let mut o = Options::default();
    if let Some(d) = opts {
        for (k, v) in d.iter() {
            let key: String = k.extract()?;
            match key.as_str() {
                "depth_kind" => o.depth_kind = v.extract()?,
                "depth_params" => o.depth_params = v.extract()?,
                "lmip_threshold" => o.lmip_threshold = v.extract()?,
                "lmip_prominence" => o.lmip_prominence = v.extract()?,
                "integrator" => o.integrator = v.extract()?,
                "dsmip_tf" => o.dsmip_tf = v.extract()?,
                "preint_px" => o.preint_px = v.extract()?,
                "preint_length" => o.preint_length = v.extract()?,
                "riemann_step" => o.riemann_step = v.extract()?,
                "use_rls" => o.use_rls = v.extract()?,
                "levels" => o.levels = v.extract()?,
                _ => return Err(value_error(format!("unknown render option '{key}'"))),
            }
        }
    }
    o.settings(mode, tf)
}

/// One view sample's PRIs held in Rust, so that a TF edit only rebuilds tables and renders.
/// `mm` `(N, N, 2)`; optionally `ls_counts` `(N, N)` with tile-major `ls_knots` `(K, 2)` and the
/// RLS-PRI; `levels`: every scalar is a multiple of 1 / (levels − 1) (8-bit stores: 256). With
/// `levels` ≤ 256 the knots' scalars are put exactly on their levels (a decoded store's can sit
/// a float step off), and the sample also keeps, made once, each pixel's (min, max) level pair,
/// each knot's level as a byte and each pixel's smallest and largest knot level, which the
/// renders on those levels read (they do not depend on the TF).
#[pyclass(name = "ViewSample", frozen, module = "pixelray._core")]
pub struct PyViewSample {
    pub inner: ViewSample,
}

#[pymethods]
impl PyViewSample {
    #[new]
    #[pyo3(signature = (mm, *, ls_counts=None, ls_knots=None, rls_counts=None, rls_knots=None, rls_run_start=None, tile_px=64, diameter=1.0, levels=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        mm: PyReadonlyArray3<'_, f32>,
        ls_counts: Option<PyReadonlyArray2<'_, u32>>,
        ls_knots: Option<PyReadonlyArray2<'_, f32>>,
        rls_counts: Option<PyReadonlyArray2<'_, u32>>,
        rls_knots: Option<PyReadonlyArray2<'_, f32>>,
        rls_run_start: Option<PyReadonlyArray1<'_, u8>>,
        tile_px: usize,
        diameter: f64,
        levels: Option<usize>,
    ) -> PyResult<Self> {
        let sh = mm.shape();
        if sh[0] != sh[1] || sh[2] != 2 {
            return Err(value_error("mm must have shape (N, N, 2)"));
        }
        let n = sh[0];
        let values: Vec<[f32; 2]> = mm
            .as_array()
            .iter()
            .copied()
            .collect::<Vec<f32>>()
            .chunks(2)
            .map(|c| [c[0], c[1]])
            .collect();
        let counts = |c: PyReadonlyArray2<'_, u32>| -> PyResult<Vec<u32>> {
            let s = c.shape();
            if s[0] != n || s[1] != n {
                return Err(value_error(format!("knot counts must have shape ({n}, {n})")));
            }
            Ok(c.as_array().iter().copied().collect())
        };
        let ls = match (ls_counts, ls_knots) {
            (Some(c), Some(k)) => Some(LsPri::new(n, tile_px, counts(c)?, knots_from(&k)?).py_err()?),
            (None, None) => None,
            _ => return Err(value_error("give both ls_counts and ls_knots")),
        };
        let rls = match (rls_counts, rls_knots, rls_run_start) {
            (Some(c), Some(k), Some(r)) => {
                let l = LsPri::new(n, tile_px, counts(c)?, knots_from(&k)?).py_err()?;
                Some(RlsPri {
                    image_px: n,
                    tile_px,
                    counts: l.counts,
                    knots: l.knots,
                    run_start: r.as_array().iter().copied().collect(),
                })
            }
            (None, None, None) => None,
            _ => return Err(value_error("give all of rls_counts, rls_knots and rls_run_start")),
        };
        let inner = ViewSample::new(MmPri { image_px: n, values }, ls, rls, diameter, levels).py_err()?;
        Ok(PyViewSample { inner })
    }

    /// Render in `mode` with `tf`; premultiplied RGBA `(N, N, 4)` float32, or into `out` when
    /// given: float32, or uint8 (each channel `round(clamp(v, 0, 1) · 255)`).
    #[pyo3(signature = (mode, tf, *, depth_kind=None, depth_params=None, lmip_threshold=None, lmip_prominence=None, integrator=None,
        dsmip_tf=None, preint_px=None, preint_length=None, riemann_step=None, use_rls=None, out=None))]
    #[allow(clippy::too_many_arguments)]
    fn render<'py>(
        &self,
        py: Python<'py>,
        mode: &str,
        tf: &PyTransferFunction,
        depth_kind: Option<String>,
        depth_params: Option<Vec<f32>>,
        lmip_threshold: Option<f32>,
        lmip_prominence: Option<f32>,
        integrator: Option<String>,
        dsmip_tf: Option<String>,
        preint_px: Option<usize>,
        preint_length: Option<f64>,
        riemann_step: Option<f64>,
        use_rls: Option<bool>,
        out: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let o = Options {
            depth_kind,
            depth_params,
            lmip_threshold,
            lmip_prominence,
            integrator,
            dsmip_tf,
            preint_px,
            preint_length,
            riemann_step,
            use_rls,
            levels: self.inner.levels,
        };
        let s = o.settings(mode, tf)?;
        let view = self.inner.view();
        let n = self.inner.mm.image_px;
        if let Some(o) = out {
            // Render into the caller's image (an interactive viewer keeps one): float32, or
            // uint8 as a viewer displays it.
            let r = || Renderer::with_table(&tf.tf, tf.table.clone(), s);
            if let Some(mut rw) = image_of::<f32>(&o, n)? {
                let px = pixels(&mut rw)?;
                py.detach(|| r()?.render_into(&view, px)).py_err()?;
            } else if let Some(mut rw) = image_of::<u8>(&o, n)? {
                let px = pixels(&mut rw)?;
                py.detach(|| r()?.render_into_rgba8(&view, px)).py_err()?;
            } else {
                return Err(value_error("out must be a float32 or uint8 array of shape (N, N, 4)"));
            }
            return Ok(o);
        }
        let img = py
            .detach(|| Renderer::with_table(&tf.tf, tf.table.clone(), s)?.render(&view))
            .py_err()?;
        let flat: Vec<f32> = img.into_flattened();
        Ok(flat.into_pyarray(py).reshape([n, n, 4])?.into_any())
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
    let rw = a
        .try_readwrite()
        .map_err(|_| value_error("out must be writable and not borrowed"))?;
    Ok(Some(rw))
}

/// The pixels of an image from [`image_of`] (it must be C-contiguous).
fn pixels<'a, T: numpy::Element>(rw: &'a mut PyReadwriteArray3<'_, T>) -> PyResult<&'a mut [[T; 4]]> {
    let flat = rw.as_slice_mut().map_err(|_| value_error("out must be C-contiguous"))?;
    Ok(flat.as_chunks_mut::<4>().0)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyViewSample>()?;
    Ok(())
}
