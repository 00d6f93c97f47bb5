//! [`Renderer`]: everything a TF edit rebuilds (tables for every mode), and the dispatch of
//! a render to its mode's accumulator.

use super::*;

/// Everything a TF edit rebuilds: the range-max table every mode reads, and the tables of
/// the mode (each mode's file builds its own).
pub struct Renderer {
    pub settings: Settings,
    pub(super) tf: TransferFunction,
    pub(super) rm: RangeMaxTable,
    pub(super) depth: DepthSpline,
    pub(super) tables: ModeTables,
}

/// The tables of a renderer's mode.
pub(super) enum ModeTables {
    Mm(mm_tables::MmTables),
    DsmipSimple(dsmip_simple::Tables),
    Dsmip(dsmip::Tables),
    Lmip(lmip::Tables),
    Emission(emission::Tables),
    Absorption(absorption::Tables),
    Average(average::Tables),
    EmissionAbsorption,
}

/// Spline modes on few levels (8-bit stores): the largest opacity `f` gives between any two
/// levels, with every pair's answer made at once for the modes that ask it per segment.
pub(super) fn level_max(s: &Settings, pairs: bool, f: impl Fn(f32, f32) -> f32) -> Option<LevelMax> {
    s.table_levels().map(|l| {
        let lm = LevelMax::new(l, f);
        if pairs {
            lm.with_pairs()
        } else {
            lm
        }
    })
}

/// How the `blank` checks ask for the opacity on a scalar range: on the levels where a level
/// table was made, else by a range-max query.
pub(super) fn opacity<'a>(level_max: &'a Option<LevelMax>, rm: &'a RangeMaxTable) -> Opacity<'a> {
    match level_max {
        Some(l) => Opacity::Levels(l),
        None => Opacity::Query(rm),
    }
}

impl Renderer {
    /// Build the tables `settings.mode` needs from `tf`.
    pub fn new(tf: &TransferFunction, settings: Settings) -> Result<Self> {
        let table = tf.table(settings.table_px)?;
        Self::with_table(tf, table, settings)
    }
    /// The same, with `tf`'s table of `settings.table_px` entries already made.
    pub fn with_table(tf: &TransferFunction, table: crate::tf::TfTable, settings: Settings) -> Result<Self> {
        settings.check()?;
        if table.len() != settings.table_px {
            return Err(Error::InvalidParameter(format!(
                "a table of {} entries for table size {}",
                table.len(),
                settings.table_px
            )));
        }
        let rm = RangeMaxTable::new(table, settings.tie, mm_tables::table_kind(&settings))?;
        let s = &settings;
        let tables = match s.mode {
            Mode::Mip | Mode::Mop | Mode::Minip => ModeTables::Mm(mm_tables::MmTables::new(&rm, s)?),
            Mode::DsmipSimple => ModeTables::DsmipSimple(dsmip_simple::Tables::new(&rm, s)),
            Mode::Dsmip => ModeTables::Dsmip(dsmip::Tables::new(tf, &rm, s)),
            Mode::Lmip => ModeTables::Lmip(lmip::Tables::new(&rm, s)),
            Mode::Emission => ModeTables::Emission(emission::Tables::new(&rm, s)),
            Mode::Absorption => ModeTables::Absorption(absorption::Tables::new(&rm, s)),
            Mode::Average => ModeTables::Average(average::Tables::new(&rm, s)),
            Mode::EmissionAbsorption => ModeTables::EmissionAbsorption,
        };
        Ok(Renderer {
            depth: DepthSpline::new(&settings.depth),
            rm,
            tf: tf.clone(),
            tables,
            settings,
        })
    }
    /// The level-pair result table of an MM mode on few levels.
    fn level_table(&self) -> Option<&(usize, LevelTable)> {
        match &self.tables {
            ModeTables::Mm(t) => t.level_table.as_ref(),
            _ => None,
        }
    }
    pub fn range_max(&self) -> &RangeMaxTable {
        &self.rm
    }
    /// Whether this mode and depth function read the RLS-PRI (when one is given).
    pub fn reads_rls(&self) -> bool {
        self.settings.use_rls
            && match self.settings.mode {
                // With a prominence the search may go on through a dip the RLS-PRI dropped.
                Mode::Lmip => self.settings.lmip_prominence == 0.0,
                Mode::Dsmip | Mode::DsmipSimple => self.depth.decreasing,
                _ => false,
            }
    }
    /// [`Renderer::render`] into `out` (row-major, `N²`): an interactive client re-renders into
    /// the image it already holds (MM modes write it in place; spline modes copy).
    pub fn render_into(&self, v: &PriView, out: &mut [Rgba]) -> Result<()> {
        let n = v.mm.image_px;
        if v.mm.values.len() != n * n {
            return Err(Error::InvalidPri("MM-PRI size does not match its image size".into()));
        }
        if out.len() != n * n {
            return Err(Error::InvalidParameter(format!(
                "an output of {} pixels for a {n}² view",
                out.len()
            )));
        }
        let s = &self.settings;
        if s.mode.uses_mm() {
            if let (Some((l, table)), Some((pl, pairs))) = (self.level_table(), v.level_pairs.filter(|p| Some(p.0) == s.table_levels())) {
                if pairs.len() != n * n || pl != *l {
                    return Err(Error::InvalidPri("level pairs do not match the MM-PRI".into()));
                }
                table.render(pairs, out);
                return Ok(());
            }
            // The MM-mode loop: one classification per pixel that hits the volume.
            out.par_iter_mut().zip(v.mm.values.par_iter()).for_each(|(o, &m)| {
                *o = if MmPri::is_empty_pixel(m) {
                    [0.0; 4]
                } else {
                    self.classify_pair(m[0], m[1])
                };
            });
            return Ok(());
        }
        self.render_splines(v, out)
    }
    /// The spline modes' loop into `out`, floats or 8 bits.
    pub(super) fn render_splines<'a, P: OutPixel>(&self, v: &PriView<'a>, out: &mut [P]) -> Result<()> {
        let (s, n) = (&self.settings, v.mm.image_px);
        if v.mm.values.len() != n * n || out.len() != n * n {
            return Err(Error::InvalidPri("MM-PRI or output size does not match its image size".into()));
        }
        let ls =
            v.ls.ok_or_else(|| Error::InvalidParameter(format!("mode {} needs the LS-PRI", s.mode.name())))?;
        if ls.image_px != n {
            return Err(Error::InvalidPri("LS-PRI and MM-PRI image sizes differ".into()));
        }
        let rls = if self.reads_rls() { v.rls } else { None };
        if let Some(r) = rls {
            if r.image_px != n || r.run_start.len() != r.knots.len() {
                return Err(Error::InvalidPri("RLS-PRI does not match the view".into()));
            }
        }
        let off = if rls.is_some() { v.rls_offsets } else { v.ls_offsets };
        // Knot levels on the levels of this renderer's tables, one per knot and one pair per pixel.
        let at = |lv: Option<LevelView<'a>>, k: usize| {
            lv.filter(|l| Some(l.m) == s.table_levels() && l.knots.len() == k && l.lengths.len() == k && l.pixels.len() == n * n)
        };
        let stored = StoredLoop {
            mm: v.mm,
            ls,
            rls,
            rls_off: off,
            ls_off: v.ls_offsets,
            ls_levels: at(v.ls_levels, ls.knots.len()),
            rls_levels: rls.and_then(|r| at(v.rls_levels, r.knots.len())),
            out,
        };
        self.dispatch(
            v.diameter,
            || v.segment_length.unwrap_or_else(|| median_segment_length(ls, v.diameter)),
            stored,
        );
        Ok(())
    }
    pub fn render(&self, v: &PriView) -> Result<Vec<Rgba>> {
        let mut out = vec![[0.0; 4]; v.mm.values.len()];
        self.render_into(v, &mut out)?;
        Ok(out)
    }
    /// [`Renderer::render_into`] an 8-bit image, as a viewer displays it: premultiplied RGBA,
    /// each channel [`to_u8`]. MM modes with a level table and the view's level pairs read an
    /// 8-bit copy of the table per pixel; other MM paths render in floats and convert; the
    /// spline modes convert each pixel as they write it.
    pub fn render_into_rgba8(&self, v: &PriView, out: &mut [[u8; 4]]) -> Result<()> {
        let n = v.mm.image_px;
        if out.len() != n * n {
            return Err(Error::InvalidParameter(format!(
                "an output of {} pixels for a {n}² view",
                out.len()
            )));
        }
        let s = &self.settings;
        let pairs = v.level_pairs.filter(|p| Some(p.0) == s.table_levels());
        if let (true, Some((l, table)), Some((_, pairs))) = (s.mode.uses_mm(), self.level_table(), pairs) {
            if pairs.len() != n * n {
                return Err(Error::InvalidPri("level pairs do not match the MM-PRI".into()));
            }
            debug_assert_eq!(table.win.len(), pair_count(*l));
            table.render(pairs, out);
            return Ok(());
        }
        if s.mode.uses_mm() {
            let img = self.render(v)?;
            out.par_iter_mut().zip(img.par_iter()).for_each(|(o, &c)| *o = rgba8(c));
            return Ok(());
        }
        self.render_splines(v, out)
    }
    /// Hand the mode's accumulator to `user`: the one place that maps a spline mode to its
    /// accumulator. `median` gives the pre-integration reference length when none is set.
    pub(crate) fn dispatch<U: AccumulatorUser>(&self, diameter: f64, median: impl FnOnce() -> f64, user: U) -> U::Out {
        match &self.tables {
            ModeTables::DsmipSimple(t) => t.run(self, diameter, user),
            ModeTables::Dsmip(t) => t.run(self, diameter, user),
            ModeTables::Lmip(t) => t.run(self, user),
            ModeTables::Emission(t) => t.run(self, user),
            ModeTables::Absorption(t) => t.run(self, user),
            ModeTables::Average(t) => t.run(self, user),
            ModeTables::EmissionAbsorption => emission_absorption::run(self, diameter, median, user),
            ModeTables::Mm(_) => unreachable!("MM modes have no accumulator"),
        }
    }
    /// Render an `n × n` image whose knots are made on the fly: `knots(p, out)` fills pixel
    /// `p`'s (row-major) spline front to back, leaving it empty for a ray that misses. MM modes
    /// read its scalar range; nothing reads an RLS-PRI. (The three orthogonal LS-PRIs render
    /// any view this way without holding a view's knots in memory.)
    pub fn render_generated(&self, n: usize, diameter: f64, preint_length: f64, knots: impl Fn(usize, &mut Vec<Knot>) + Sync) -> Vec<Rgba> {
        if self.settings.mode.uses_mm() {
            return (0..n * n)
                .into_par_iter()
                .map_init(Vec::new, |buf, p| {
                    buf.clear();
                    knots(p, buf);
                    let mm = crate::pri::mm::min_max(buf);
                    self.classify_mm(mm[0], mm[1]).unwrap_or([0.0; 4])
                })
                .collect();
        }
        self.dispatch(diameter, || preint_length, GeneratedLoop { n, knots })
    }
    /// The premultiplied result of an MM mode (`mip`, `mop`, `minip`) for one `(min, max)`
    /// pair, as [`Renderer::render`] gives it for a pixel; `None` for an empty pair or a mode
    /// that reads splines. Off-sample MM slabs classify their texels with it.
    pub fn classify_mm(&self, lo: f32, hi: f32) -> Option<Rgba> {
        if MmPri::is_empty_pixel([lo, hi]) || !self.settings.mode.uses_mm() {
            return None;
        }
        Some(self.classify_pair(lo, hi))
    }
    /// [`Renderer::classify_mm`] for a non-empty pair in an MM mode.
    #[inline]
    pub(super) fn classify_pair(&self, lo: f32, hi: f32) -> Rgba {
        match &self.tables {
            ModeTables::Mm(t) => t.classify(&self.rm, self.settings.mode, lo, hi),
            _ => unreachable!("an MM mode"),
        }
    }
    /// Hand the emission–absorption accumulator of this renderer's integrator (for splines like
    /// those of `ls`) to `user`: the layered slab images integrate with exactly the projection's
    /// segment integrator.
    pub(crate) fn with_ea_accumulator<U: AccumulatorUser>(&self, ls: &LsPri, diameter: f64, user: U) -> Result<U::Out> {
        if self.settings.mode != Mode::EmissionAbsorption {
            return Err(Error::InvalidParameter(format!(
                "slab images integrate emission_absorption, not {}",
                self.settings.mode.name()
            )));
        }
        Ok(self.dispatch(diameter, || median_segment_length(ls, diameter), user))
    }
    pub fn transfer_function(&self) -> &TransferFunction {
        &self.tf
    }
}

/// The median length of a view's non-zero segments (the pre-integration reference length).
pub fn median_segment_length(ls: &LsPri, diameter: f64) -> f64 {
    let off = knot_offsets(&ls.counts, ls.image_px, ls.tile_px);
    let mut l: Vec<f32> = Vec::new();
    // Every 7th pixel is plenty for a median.
    for (p, (&o, &c)) in off.iter().zip(&ls.counts).enumerate().step_by(7) {
        let _ = p;
        let k = &ls.knots[o as usize..(o + c as u64) as usize];
        l.extend(k.windows(2).map(|w| w[1].t - w[0].t).filter(|&d| d > 0.0));
    }
    if l.is_empty() {
        return diameter / 512.0;
    }
    let mid = l.len() / 2;
    let (_, m, _) = l.select_nth_unstable_by(mid, f32::total_cmp);
    *m as f64
}
