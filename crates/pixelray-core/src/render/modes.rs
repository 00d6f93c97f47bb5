//! The projection modes and the settings of a render: every mode's name, what it reads,
//! and the defaults.

use super::*;

/// Projection modes, with the same strings in Rust, Python, JSON and TypeScript.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    Mip,
    Mop,
    Minip,
    DsmipSimple,
    Dsmip,
    Lmip,
    Emission,
    Absorption,
    EmissionAbsorption,
    Average,
}

/// What a mode reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    Mm,
    Ls,
}

impl Mode {
    pub const ALL: [Mode; 10] = [
        Mode::Mip,
        Mode::Mop,
        Mode::Minip,
        Mode::DsmipSimple,
        Mode::Dsmip,
        Mode::Lmip,
        Mode::Emission,
        Mode::Absorption,
        Mode::EmissionAbsorption,
        Mode::Average,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Mode::Mip => "mip",
            Mode::Mop => "mop",
            Mode::Minip => "minip",
            Mode::DsmipSimple => "dsmip_simple",
            Mode::Dsmip => "dsmip",
            Mode::Lmip => "lmip",
            Mode::Emission => "emission",
            Mode::Absorption => "absorption",
            Mode::EmissionAbsorption => "emission_absorption",
            Mode::Average => "average",
        }
    }
    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL.iter().copied().find(|m| m.name() == s).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|m| m.name()).collect();
            Error::InvalidParameter(format!("unknown mode '{s}' (expected one of {})", names.join(", ")))
        })
    }
    pub fn source(self) -> Source {
        match self {
            Mode::Mip | Mode::Mop | Mode::Minip => Source::Mm,
            _ => Source::Ls,
        }
    }
    /// Whether the mode reads the MM-PRI only.
    pub fn uses_mm(self) -> bool {
        self.source() == Source::Mm
    }
}

/// How `emission_absorption` integrates a segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integrator {
    /// 2D pre-integrated table at a reference length, scaled to each segment's length.
    PreIntegrated,
    /// Self-attenuating substeps per segment (the accuracy reference).
    Exact,
    /// Midpoint samples at a fixed step, composited.
    Riemann,
}

impl Integrator {
    pub const ALL: [Integrator; 3] = [Integrator::PreIntegrated, Integrator::Exact, Integrator::Riemann];
    pub fn name(self) -> &'static str {
        match self {
            Integrator::PreIntegrated => "preintegrated",
            Integrator::Exact => "exact",
            Integrator::Riemann => "riemann",
        }
    }
    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL
            .iter()
            .copied()
            .find(|m| m.name() == s)
            .ok_or_else(|| Error::InvalidParameter(format!("unknown integrator '{s}' (expected preintegrated, exact or riemann)")))
    }
}

/// Which TF form `dsmip` searches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TfForm {
    /// The uniform table (`T_const`): subsegments sampled at the table entries (getmax).
    Table,
    /// The knot list (`T_lin`): the analytic maximum of the quadratic product per piece.
    Knots,
}

impl TfForm {
    pub const ALL: [TfForm; 2] = [TfForm::Table, TfForm::Knots];
    pub fn name(self) -> &'static str {
        match self {
            TfForm::Table => "table",
            TfForm::Knots => "knots",
        }
    }
    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL
            .iter()
            .copied()
            .find(|m| m.name() == s)
            .ok_or_else(|| Error::InvalidParameter(format!("unknown TF form '{s}' (expected table or knots)")))
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub mode: Mode,
    pub tie: TieRule,
    /// TF table entries (256 … 65,536).
    pub table_px: usize,
    pub depth: DepthFunction,
    /// `lmip` threshold on the intensity.
    pub lmip_threshold: f32,
    /// `lmip`: how far the intensity must fall below its running peak to end the search
    /// (0: the first step that does not rise ends it, the seed's literal rule).
    pub lmip_prominence: f32,
    pub integrator: Integrator,
    pub dsmip_tf: TfForm,
    /// Side of the pre-integrated 2D table.
    pub preint_px: usize,
    /// Its reference length in world units; `None`: the view's median segment length.
    pub preint_length: Option<f64>,
    /// Riemann step in normalised depth.
    pub riemann_step: f64,
    /// Use the RLS-PRI where it gives the same image (and it is given).
    pub use_rls: bool,
    /// Every scalar in the PRIs is a multiple of `1 / (levels − 1)` (8-bit stores: 256,
    /// 16-bit stores: 65,536). The fast paths' tables are made on [`Settings::table_levels`].
    pub levels: Option<usize>,
    /// Render scalars of more than [`MAX_LEVELS`] levels as they are, not on the tables'
    /// levels ([`Settings::table_levels`]): exact, and several times slower.
    pub exact_scalars: bool,
}

/// Default `lmip` prominence: 0.02 of the intensity range (5/255), above the intensity error
/// of an ε = 0.005 spline under a steep TF and below any feature a user would call a peak.
pub const DEFAULT_LMIP_PROMINENCE: f32 = 0.02;

/// Most scalar levels for the level-table fast paths.
pub use crate::tf::levels::{knot_levels, snap_to_levels, table_levels, KnotLevels, LevelView, MAX_LEVELS};

impl Settings {
    pub fn new(mode: Mode) -> Self {
        Settings {
            mode,
            tie: TieRule::Smaller,
            table_px: 4096,
            depth: DepthFunction::default(),
            lmip_threshold: 0.5,
            lmip_prominence: DEFAULT_LMIP_PROMINENCE,
            integrator: Integrator::PreIntegrated,
            dsmip_tf: TfForm::Knots,
            preint_px: 256,
            preint_length: None,
            riemann_step: 1.0 / 1024.0,
            use_rls: true,
            levels: None,
            exact_scalars: false,
        }
    }
    /// The scalar levels the fast paths' tables are made on (level-pair tables, each knot's
    /// level as a byte, [`crate::tf::levels::table_levels`]): the scalars' own where they are
    /// at most [`MAX_LEVELS`] (8-bit stores: exact), else [`MAX_LEVELS`] (16-bit stores: each
    /// scalar rounded to the nearest of 256 levels, at most `1 / 510` of the value range, under
    /// the default ε of the splines; `docs/render-modes.md` bounds the error). `None` with
    /// [`Settings::exact_scalars`] or for scalars on no levels (floats as cast).
    pub fn table_levels(&self) -> Option<usize> {
        if self.exact_scalars && self.levels.is_some_and(|l| l > MAX_LEVELS) {
            return None;
        }
        crate::tf::levels::table_levels(self.levels)
    }
    pub fn check(&self) -> Result<()> {
        self.depth.check()?;
        let bad = |m: String| Err(Error::InvalidParameter(m));
        if !(256..=65536).contains(&self.table_px) {
            return bad(format!("TF table size {} must be 256..65536", self.table_px));
        }
        if !(self.lmip_threshold.is_finite() && (0.0..=1.0).contains(&self.lmip_threshold)) {
            return bad(format!("lmip threshold {} must be in [0, 1]", self.lmip_threshold));
        }
        if !(self.lmip_prominence.is_finite() && (0.0..=1.0).contains(&self.lmip_prominence)) {
            return bad(format!("lmip prominence {} must be in [0, 1]", self.lmip_prominence));
        }
        if !(2..=4096).contains(&self.preint_px) {
            return bad(format!("pre-integration table side {} must be 2..4096", self.preint_px));
        }
        if let Some(l) = self.preint_length {
            if !(l.is_finite() && l > 0.0) {
                return bad(format!("pre-integration length {l} must be > 0"));
            }
        }
        if let Some(l) = self.levels {
            if l < 2 {
                return bad(format!("scalar levels {l} must be ≥ 2"));
            }
        }
        if !(self.riemann_step.is_finite() && self.riemann_step > 0.0 && self.riemann_step <= 1.0) {
            return bad(format!("Riemann step {} must be in (0, 1]", self.riemann_step));
        }
        Ok(())
    }
}
