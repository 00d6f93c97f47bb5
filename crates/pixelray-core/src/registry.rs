//! Every name and default the other languages share, in one place: the modes and what each
//! reads, the simplifiers, samplings, integrators, TF forms and tie rules, the render
//! settings' defaults ([`Settings::new`]) and the build's. Python reads it from
//! `pixelray._core.registry()`; `make goldens` writes it to `web/src/registry.json` for the
//! browser client and its tests; a test fails where a language lists them by hand.
//!
//! Options by those names ([`Settings::from_options`], [`CastParams::from_options`]) are
//! parsed here too, so that a binding only converts its language's values to [`Value`]s.

use crate::pri::{CastParams, Sampling};
use crate::render::{DepthFunction, Integrator, Mode, Settings, Source, TfForm};
use crate::spline::Simplifier;
use crate::tf::TieRule;
use crate::{Error, Result};

/// The build's defaults (`pixelray build`).
pub const DEFAULT_EPSILON: f64 = 0.005;
pub const DEFAULT_STEP_VOX: f64 = 0.5;
pub const DEFAULT_SIMPLIFIER: Simplifier = Simplifier::LokovicVeach;
pub const DEFAULT_SAMPLING: &str = "uniform";
pub const DEFAULT_TILE_PX: usize = 64;
/// Samplings of the cast (`pri::Sampling`).
pub const SAMPLINGS: [&str; 2] = ["uniform", "faces"];

/// One mode: its name and the PRI it reads (`"mm"` or `"ls"`).
#[derive(Debug, Clone, PartialEq)]
pub struct ModeEntry {
    pub name: &'static str,
    pub reads: &'static str,
}

/// A value of the registry's defaults, or of an option by name.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Floats(Vec<f64>),
}

/// Options by name, as a binding passes them (a name given twice: the last wins).
pub type Options = [(String, Value)];

fn wrong(key: &str, what: &str, v: &Value) -> Error {
    Error::InvalidParameter(format!("option '{key}' must be {what}, not {v:?}"))
}

impl Value {
    pub fn float(&self, key: &str) -> Result<f64> {
        match *self {
            Value::Float(f) => Ok(f),
            Value::Int(i) => Ok(i as f64),
            _ => Err(wrong(key, "a number", self)),
        }
    }
    pub fn count(&self, key: &str) -> Result<usize> {
        match *self {
            Value::Int(i) if i >= 0 => Ok(i as usize),
            _ => Err(wrong(key, "a whole number ≥ 0", self)),
        }
    }
    pub fn flag(&self, key: &str) -> Result<bool> {
        match *self {
            Value::Bool(b) => Ok(b),
            _ => Err(wrong(key, "true or false", self)),
        }
    }
    pub fn text(&self, key: &str) -> Result<&str> {
        match self {
            Value::Str(s) => Ok(s),
            _ => Err(wrong(key, "a name", self)),
        }
    }
    pub fn floats(&self, key: &str) -> Result<Vec<f64>> {
        match self {
            Value::Floats(f) => Ok(f.clone()),
            Value::Float(_) | Value::Int(_) => Ok(vec![self.float(key)?]),
            _ => Err(wrong(key, "a list of numbers", self)),
        }
    }
}

/// The last value given for `key`.
fn get<'a>(opts: &'a Options, key: &str) -> Option<&'a Value> {
    opts.iter().rev().find(|(k, _)| k == key).map(|(_, v)| v)
}

fn unknown(opts: &Options, known: &[&str], what: &str) -> Result<()> {
    match opts.iter().find(|(k, _)| !known.contains(&k.as_str())) {
        Some((k, _)) => Err(Error::InvalidParameter(format!(
            "unknown {what} option '{k}' (expected one of {})",
            known.join(", ")
        ))),
        None => Ok(()),
    }
}

/// The render options [`Settings::from_options`] takes.
pub const RENDER_OPTIONS: [&str; 14] = [
    "tie",
    "table_px",
    "depth_kind",
    "depth_params",
    "lmip_threshold",
    "lmip_prominence",
    "integrator",
    "dsmip_tf",
    "preint_px",
    "preint_length",
    "riemann_step",
    "use_rls",
    "levels",
    "exact_scalars",
];

/// The cast options [`CastParams::from_options`] takes.
pub const CAST_OPTIONS: [&str; 10] = [
    "sampling",
    "step_vox",
    "simplifier",
    "epsilon",
    "tile_px",
    "skip_empty",
    "exact_mm",
    "rls",
    "peaks",
    "pin_extrema",
];

impl DepthFunction {
    /// A depth function from its kind and numbers, as [`DepthFunction::kind_params`] names them.
    pub fn from_kind_params(kind: &str, p: &[f32]) -> Result<Self> {
        let d = match (kind, p.len()) {
            ("ramp", 2) => DepthFunction::Ramp { near: p[0], far: p[1] },
            ("exponential", 1) => DepthFunction::Exponential { density: p[0] },
            ("spline", n) if n >= 2 && n % 2 == 0 => DepthFunction::Spline(p.chunks(2).map(|c| (c[0], c[1])).collect()),
            _ => {
                return Err(Error::InvalidParameter(format!(
                    "depth function '{kind}' with {} numbers (expected ramp: near, far; exponential: density; spline: u, d pairs)",
                    p.len()
                )))
            }
        };
        d.check()?;
        Ok(d)
    }
}

impl Settings {
    /// The settings of a render in `mode`: the defaults ([`Settings::new`]), then `opts` by
    /// the names of [`RENDER_OPTIONS`] (`depth_kind` and `depth_params` together: one given
    /// alone keeps the default's other half), checked.
    pub fn from_options(mode: &str, opts: &Options) -> Result<Self> {
        unknown(opts, &RENDER_OPTIONS, "render")?;
        let mut s = Settings::new(Mode::parse(mode)?);
        let (kind, params) = s.depth.kind_params();
        let (k, p) = (get(opts, "depth_kind"), get(opts, "depth_params"));
        if k.is_some() || p.is_some() {
            let kind = match k {
                Some(v) => v.text("depth_kind")?,
                None => kind,
            };
            let params: Vec<f32> = match p {
                Some(v) => v.floats("depth_params")?.into_iter().map(|x| x as f32).collect(),
                None => params,
            };
            s.depth = DepthFunction::from_kind_params(kind, &params)?;
        }
        for (key, v) in opts {
            let key = key.as_str();
            match key {
                "tie" => s.tie = TieRule::parse(v.text(key)?)?,
                "table_px" => s.table_px = v.count(key)?,
                "lmip_threshold" => s.lmip_threshold = v.float(key)? as f32,
                "lmip_prominence" => s.lmip_prominence = v.float(key)? as f32,
                "integrator" => s.integrator = Integrator::parse(v.text(key)?)?,
                "dsmip_tf" => s.dsmip_tf = TfForm::parse(v.text(key)?)?,
                "preint_px" => s.preint_px = v.count(key)?,
                "preint_length" => s.preint_length = Some(v.float(key)?),
                "riemann_step" => s.riemann_step = v.float(key)?,
                "use_rls" => s.use_rls = v.flag(key)?,
                "levels" => s.levels = Some(v.count(key)?),
                "exact_scalars" => s.exact_scalars = v.flag(key)?,
                _ => {}
            }
        }
        s.check()?;
        Ok(s)
    }
}

impl CastParams {
    /// The parameters of a cast: the build's defaults, then `opts` by the names of
    /// [`CAST_OPTIONS`], checked.
    pub fn from_options(opts: &Options) -> Result<Self> {
        unknown(opts, &CAST_OPTIONS, "cast")?;
        let f = |key: &str, d: f64| get(opts, key).map_or(Ok(d), |v| v.float(key));
        let t = |key: &str, d: &'static str| get(opts, key).map_or(Ok(d), |v| v.text(key));
        let sampling = Sampling::parse(t("sampling", DEFAULT_SAMPLING)?, f("step_vox", DEFAULT_STEP_VOX)?)?;
        let simplifier = Simplifier::parse(t("simplifier", DEFAULT_SIMPLIFIER.name())?)?;
        let tile_px = get(opts, "tile_px").map_or(Ok(DEFAULT_TILE_PX), |v| v.count("tile_px"))?;
        let mut p = CastParams::new(sampling, simplifier, f("epsilon", DEFAULT_EPSILON)?, tile_px)?;
        for (key, v) in opts {
            let key = key.as_str();
            match key {
                "skip_empty" => p.skip_empty = v.flag(key)?,
                "exact_mm" => p.exact_mm = v.flag(key)?,
                "rls" => p.rls = v.flag(key)?,
                "peaks" => p.peaks = v.flag(key)?,
                "pin_extrema" => p.pin_extrema = v.flag(key)?,
                _ => {}
            }
        }
        Ok(p)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Registry {
    pub modes: Vec<ModeEntry>,
    pub simplifiers: Vec<&'static str>,
    pub samplings: Vec<&'static str>,
    pub integrators: Vec<&'static str>,
    pub tf_forms: Vec<&'static str>,
    pub tie_rules: Vec<&'static str>,
    /// Render settings' defaults by their option names.
    pub render: Vec<(&'static str, Value)>,
    /// Build defaults by their parameter names.
    pub build: Vec<(&'static str, Value)>,
}

/// The registry.
pub fn registry() -> Registry {
    let s = Settings::new(Mode::Mip);
    let (depth_kind, depth_params) = s.depth.kind_params();
    let depth_params = depth_params.into_iter().map(decimal).collect();
    Registry {
        modes: Mode::ALL
            .iter()
            .map(|m| ModeEntry {
                name: m.name(),
                reads: if m.source() == Source::Mm { "mm" } else { "ls" },
            })
            .collect(),
        simplifiers: Simplifier::ALL.iter().map(|s| s.name()).collect(),
        samplings: SAMPLINGS.to_vec(),
        integrators: Integrator::ALL.iter().map(|i| i.name()).collect(),
        tf_forms: TfForm::ALL.iter().map(|f| f.name()).collect(),
        tie_rules: TieRule::ALL.iter().map(|t| t.name()).collect(),
        render: vec![
            ("tie", Value::Str(s.tie.name().into())),
            ("table_px", Value::Int(s.table_px as i64)),
            ("depth_kind", Value::Str(depth_kind.into())),
            ("depth_params", Value::Floats(depth_params)),
            // Through their decimal forms, so that 0.5 and 0.02 read as written (f32 → f64).
            ("lmip_threshold", Value::Float(decimal(s.lmip_threshold))),
            ("lmip_prominence", Value::Float(decimal(s.lmip_prominence))),
            ("integrator", Value::Str(s.integrator.name().into())),
            ("dsmip_tf", Value::Str(s.dsmip_tf.name().into())),
            ("preint_px", Value::Int(s.preint_px as i64)),
            ("riemann_step", Value::Float(s.riemann_step)),
            ("use_rls", Value::Bool(s.use_rls)),
            ("exact_scalars", Value::Bool(s.exact_scalars)),
        ],
        build: vec![
            ("epsilon", Value::Float(DEFAULT_EPSILON)),
            ("step_vox", Value::Float(DEFAULT_STEP_VOX)),
            ("simplifier", Value::Str(DEFAULT_SIMPLIFIER.name().into())),
            ("sampling", Value::Str(DEFAULT_SAMPLING.into())),
            ("tile_px", Value::Int(DEFAULT_TILE_PX as i64)),
        ],
    }
}

/// A name as a JSON string (the registry's names and values are plain ASCII words).
fn json_str(s: &str) -> String {
    let mut o = String::from('"');
    for c in s.chars() {
        match c {
            '"' | '\\' => o.extend(['\\', c]),
            c if (c as u32) < 0x20 => o.push_str(&format!("\\u{:04x}", c as u32)),
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

impl Value {
    /// The value as JSON (a float keeps a decimal point, so that JSON readers see a float).
    pub fn to_json(&self) -> String {
        let num = |f: f64| {
            if f.fract() == 0.0 && f.abs() < 1e15 {
                format!("{f:.1}")
            } else {
                format!("{f}")
            }
        };
        match self {
            Value::Bool(b) => b.to_string(),
            Value::Int(i) => i.to_string(),
            Value::Float(f) => num(*f),
            Value::Str(s) => json_str(s),
            Value::Floats(f) => format!("[{}]", f.iter().map(|&x| num(x)).collect::<Vec<_>>().join(", ")),
        }
    }
}

impl Registry {
    /// The registry as one JSON object: `{modes: [{name, reads}], simplifiers, samplings,
    /// integrators, tf_forms, tie_rules, defaults: {render: {...}, build: {...}}}`, as every
    /// language reads it.
    pub fn to_json(&self) -> String {
        let list = |v: &[&str]| format!("[{}]", v.iter().map(|s| json_str(s)).collect::<Vec<_>>().join(", "));
        let obj = |v: &[(&str, Value)]| {
            let items: Vec<String> = v.iter().map(|(k, v)| format!("{}: {}", json_str(k), v.to_json())).collect();
            format!("{{{}}}", items.join(", "))
        };
        let modes: Vec<String> = self
            .modes
            .iter()
            .map(|m| format!("{{\"name\": {}, \"reads\": {}}}", json_str(m.name), json_str(m.reads)))
            .collect();
        format!(
            "{{\"modes\": [{}], \"simplifiers\": {}, \"samplings\": {}, \"integrators\": {}, \"tf_forms\": {}, \"tie_rules\": {}, \"defaults\": {{\"render\": {}, \"build\": {}}}}}",
            modes.join(", "),
            list(&self.simplifiers),
            list(&self.samplings),
            list(&self.integrators),
            list(&self.tf_forms),
            list(&self.tie_rules),
            obj(&self.render),
            obj(&self.build)
        )
    }
}

/// An f32 as the f64 of its shortest decimal form (0.3 reads as 0.3, not 0.30000001).
pub fn decimal(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(v as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_registry_names_what_the_parsers_take() {
        let r = registry();
        assert_eq!(r.modes.len(), Mode::ALL.len());
        for m in &r.modes {
            let mode = Mode::parse(m.name).unwrap();
            assert_eq!(m.reads == "mm", mode.uses_mm());
        }
        for s in &r.simplifiers {
            Simplifier::parse(s).unwrap();
        }
        for i in &r.integrators {
            Integrator::parse(i).unwrap();
        }
        for f in &r.tf_forms {
            TfForm::parse(f).unwrap();
        }
        for t in &r.tie_rules {
            TieRule::parse(t).unwrap();
        }
        for s in &r.samplings {
            crate::pri::Sampling::parse(s, DEFAULT_STEP_VOX).unwrap();
        }
        assert!(r.samplings.contains(&DEFAULT_SAMPLING));
        assert!(r.render.contains(&("lmip_threshold", Value::Float(0.5))));
        assert!(r.render.contains(&("lmip_prominence", Value::Float(0.02))));
    }

    #[test]
    fn the_registry_reads_as_json() {
        let j = registry().to_json();
        assert!(j.starts_with("{\"modes\": [{\"name\": \"mip\", \"reads\": \"mm\"}"), "{j}");
        assert!(
            j.contains("\"lmip_threshold\": 0.5,") && j.contains("\"depth_params\": [1.0, 0.2]"),
            "{j}"
        );
        assert!(j.contains("\"use_rls\": true") && j.contains("\"epsilon\": 0.005"), "{j}");
        assert_eq!(j.matches('{').count(), j.matches('}').count());
        assert_eq!(Value::Str("a\"b".into()).to_json(), "\"a\\\"b\"");
    }

    fn opts(v: &[(&str, Value)]) -> Vec<(String, Value)> {
        v.iter().map(|(k, v)| (k.to_string(), v.clone())).collect()
    }

    #[test]
    fn the_defaults_read_back_as_options_give_the_defaults() {
        let r = registry();
        let render = opts(&r.render);
        for m in Mode::ALL {
            assert_eq!(Settings::from_options(m.name(), &render).unwrap(), Settings::new(m));
            assert_eq!(Settings::from_options(m.name(), &[]).unwrap(), Settings::new(m));
        }
        let build: Vec<(String, Value)> = opts(&r.build)
            .into_iter()
            .filter(|(k, _)| CAST_OPTIONS.contains(&k.as_str()))
            .collect();
        assert_eq!(build.len(), r.build.len(), "every build default is a cast option");
        assert_eq!(CastParams::from_options(&build).unwrap(), CastParams::from_options(&[]).unwrap());
    }

    #[test]
    fn options_are_parsed_and_checked() {
        let s = Settings::from_options(
            "lmip",
            &opts(&[
                ("lmip_threshold", Value::Int(0)),
                ("depth_kind", Value::Str("exponential".into())),
                ("depth_params", Value::Float(2.0)),
                ("levels", Value::Int(256)),
            ]),
        )
        .unwrap();
        assert_eq!(s.lmip_threshold, 0.0);
        assert_eq!(s.depth, DepthFunction::Exponential { density: 2.0 });
        assert_eq!(s.levels, Some(256));
        let err = |mode: &str, o: &[(&str, Value)]| Settings::from_options(mode, &opts(o)).unwrap_err().to_string();
        assert!(err("mip", &[("lmip_treshold", Value::Float(0.1))]).contains("unknown render option 'lmip_treshold'"));
        assert!(err("mip", &[("use_rls", Value::Int(1))]).contains("true or false"));
        assert!(err("mip", &[("lmip_threshold", Value::Float(2.0))]).contains("[0, 1]"));
        assert!(err("mip", &[("depth_kind", Value::Str("exponential".into()))]).contains("with 2 numbers"));
        assert!(err("blend", &[]).contains("unknown mode"));
        let p = CastParams::from_options(&opts(&[("sampling", Value::Str("faces".into())), ("rls", Value::Bool(false))])).unwrap();
        assert_eq!((p.sampling, p.rls), (Sampling::Faces, false));
        let e = CastParams::from_options(&opts(&[("epsilon", Value::Float(-1.0))])).unwrap_err();
        assert!(e.to_string().contains("epsilon") || e.to_string().contains("ε"), "{e}");
    }
}
