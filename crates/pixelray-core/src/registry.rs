//! Every name and default the other languages share, in one place: the modes and what each
//! reads, the simplifiers, samplings, integrators, TF forms and tie rules, the render
//! settings' defaults ([`Settings::new`]) and the build's. Python reads it from
//! `pixelray._core.registry()`; `make goldens` writes it to `web/src/registry.json` for the
//! browser client and its tests; a test fails where a language lists them by hand.

use crate::render::{Integrator, Mode, Settings, Source, TfForm};
use crate::spline::Simplifier;
use crate::tf::TieRule;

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

/// A value of the registry's defaults.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(&'static str),
    Floats(Vec<f64>),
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
    let depth_params = depth_params.into_iter().map(f64_of).collect();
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
            ("tie", Value::Str(s.tie.name())),
            ("table_px", Value::Int(s.table_px as i64)),
            ("depth_kind", Value::Str(depth_kind)),
            ("depth_params", Value::Floats(depth_params)),
            // Through their decimal forms, so that 0.5 and 0.02 read as written (f32 → f64).
            ("lmip_threshold", Value::Float(f64_of(s.lmip_threshold))),
            ("lmip_prominence", Value::Float(f64_of(s.lmip_prominence))),
            ("integrator", Value::Str(s.integrator.name())),
            ("dsmip_tf", Value::Str(s.dsmip_tf.name())),
            ("preint_px", Value::Int(s.preint_px as i64)),
            ("riemann_step", Value::Float(s.riemann_step)),
            ("use_rls", Value::Bool(s.use_rls)),
        ],
        build: vec![
            ("epsilon", Value::Float(DEFAULT_EPSILON)),
            ("step_vox", Value::Float(DEFAULT_STEP_VOX)),
            ("simplifier", Value::Str(DEFAULT_SIMPLIFIER.name())),
            ("sampling", Value::Str(DEFAULT_SAMPLING)),
            ("tile_px", Value::Int(DEFAULT_TILE_PX as i64)),
        ],
    }
}

/// An f32 as the f64 of its shortest decimal form.
fn f64_of(v: f32) -> f64 {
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
}
