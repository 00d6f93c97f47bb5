//! [`Renderer`]: everything a TF edit rebuilds (tables for every mode), and the dispatch of
//! a render to its mode's accumulator.

use super::*;

/// Everything a TF edit rebuilds: tables for every mode.
pub struct Renderer {
    pub settings: Settings,
    pub(super) tf: TransferFunction,
    pub(super) rm: RangeMaxTable,
    pub(super) rmin: Option<RangeMaxTable>,
    pub(super) spline: Option<SplineRangeMax>,
    pub(super) glow: Option<IntegralTable<3>>,
    pub(super) extinction: Option<IntegralTable<1>>,
    pub(super) depth: DepthSpline,
    /// MM modes with few scalar levels: the premultiplied result for every level pair.
    pub(super) level_table: Option<(usize, LevelTable)>,
    /// lmip, dsmip_simple: the entries where the opacity turns ([`alpha_turns`]).
    pub(super) turns: Vec<u32>,
    /// Spline modes on few levels: the largest opacity between any two of them (of the TF's
    /// knots for dsmip on them, else of its table).
    pub(super) level_max: Option<LevelMax>,
    /// lmip on few levels: which level pairs reach its threshold.
    pub(super) level_reach: Option<LevelsReaching>,
    /// dsmip with `T_lin` on few levels: where each level sits among the TF's knots.
    pub(super) lin_levels: Option<dsmip::LinLevels>,
}

/// The result of an MM mode for every pair of scalar levels `i ≤ j`: row `i` is a running
/// range-max from level `i`, extended level by level with the range-max of `[s_{j−1}, s_j]`,
/// so ties resolve as in the direct query. Every result is then one of `2L − 1` candidates
/// (the `L` level samples and the `L − 1` gaps), so the table keeps the candidates' colours
/// and, per pair (the upper triangle, row by row, [`pair_index`]), which one wins: two bytes
/// a pair, which a TF edit writes and a render reads from cache.
pub(super) struct LevelTable {
    /// Premultiplied results: level `i`'s sample at `i`, the gap `[s_{j−1}, s_j]` at `L − 1 + j`.
    pub(super) cand: Vec<Rgba>,
    pub(super) win: Vec<u16>,
}

pub(super) fn level_table(rm: &RangeMaxTable, l: usize, f: impl Fn([f32; 4]) -> Rgba) -> LevelTable {
    let s = |i: usize| i as f32 / (l - 1) as f32;
    let start: Vec<[f32; 4]> = (0..l).map(|i| rm.table().sample(s(i))).collect();
    let gaps: Vec<[f32; 4]> = (1..l).map(|j| rm.query(s(j - 1), s(j))).collect();
    let tie = rm.tie();
    let key = |c: &[f32; 4]| if rm.is_min() { -c[3] } else { c[3] };
    let mut win = vec![0u16; pair_count(l)];
    // The rows of the upper triangle (j ≥ i), in parallel: a TF edit waits for this table.
    let mut rows = Vec::with_capacity(l);
    let mut rest = &mut win[..];
    for i in 0..l {
        let (row, tail) = rest.split_at_mut(l - i);
        rows.push(row);
        rest = tail;
    }
    rows.into_par_iter().enumerate().for_each(|(i, row)| {
        let (mut best, mut at) = (start[i], i as u16);
        row[0] = at;
        for j in i + 1..l {
            let g = gaps[j - 1];
            if crate::tf::wins(key(&g), key(&best), tie) {
                (best, at) = (g, (l - 1 + j) as u16);
            }
            row[j - i] = at;
        }
    });
    let cand = start.iter().chain(&gaps).map(|&c| f(c)).collect();
    LevelTable { cand, win }
}

impl LevelTable {
    #[inline]
    pub(super) fn at(&self, i: usize, j: usize, l: usize) -> Rgba {
        self.cand[self.win[pair_index(i, j, l)] as usize]
    }
    /// Every pixel from its level pair ([`level_pairs`]): one read of two bytes and one of a
    /// small candidate table, in chunks large enough to amortise the threads.
    pub(super) fn render<P: OutPixel>(&self, pairs: &[u32], out: &mut [P]) {
        let cand: Vec<P> = self.cand.iter().map(|&c| P::from_rgba(c)).collect();
        const CHUNK: usize = 16384;
        out.par_chunks_mut(CHUNK).zip(pairs.par_chunks(CHUNK)).for_each(|(o, p)| {
            for (o, &p) in o.iter_mut().zip(p) {
                *o = if p == NO_PAIR {
                    P::CLEAR
                } else {
                    cand[self.win[p as usize] as usize]
                };
            }
        });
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
        let m = settings.mode;
        // MM modes with a level table ask only `levels` short queries: the seed's sample table
        // (built in O(n)) answers them faster than building an O(1)-query table would.
        let few_queries = matches!(m, Mode::Mip | Mode::Mop | Mode::Minip) && settings.levels.is_some_and(|l| l <= MAX_LEVELS);
        let kind = if few_queries { TableKind::Sample } else { TableKind::Sparse };
        let rmin = match m {
            Mode::Minip => Some(RangeMaxTable::new_min_of_kind(table.clone(), settings.tie, kind)?),
            _ => None,
        };
        let spline = (m == Mode::Dsmip && settings.dsmip_tf == TfForm::Knots).then(|| SplineRangeMax::new(tf.clone(), settings.tie));
        let glow = (m == Mode::Emission).then(|| {
            IntegralTable::new(&table, |c, d| {
                [
                    c[0] as f64 * c[3] as f64 * d,
                    c[1] as f64 * c[3] as f64 * d,
                    c[2] as f64 * c[3] as f64 * d,
                ]
            })
        });
        let extinction = match m {
            Mode::Absorption => Some(IntegralTable::new(&table, |c, d| [c[3] as f64 * d])),
            Mode::Average => Some(IntegralTable::new(&table, |c, _| [c[3] as f64])),
            _ => None,
        };
        // Splines on few levels (8-bit stores): one table read per segment.
        let exact_levels = settings.levels.filter(|&l| l <= MAX_LEVELS);
        let (glow, extinction) = match exact_levels {
            Some(l) => (glow.map(|t| t.at_levels(l)), extinction.map(|t| t.at_levels(l))),
            None => (glow, extinction),
        };
        let rm = RangeMaxTable::new(table, settings.tie, kind)?;
        let grey = |c: [f32; 4]| [c[3], c[3], c[3], 1.0];
        let level_table = match (settings.levels, m) {
            (Some(l), Mode::Mip) if l <= MAX_LEVELS => Some((l, level_table(&rm, l, grey))),
            (Some(l), Mode::Mop) if l <= MAX_LEVELS => Some((l, level_table(&rm, l, |c| [c[0] * c[3], c[1] * c[3], c[2] * c[3], c[3]]))),
            (Some(l), Mode::Minip) if l <= MAX_LEVELS => {
                let rmin = rmin.as_ref().expect("built for minip");
                Some((l, level_table(rmin, l, grey)))
            }
            _ => None,
        };
        let turns = if matches!(m, Mode::Lmip | Mode::DsmipSimple) {
            alpha_turns(rm.table())
        } else {
            Vec::new()
        };
        let level_max = exact_levels.filter(|_| !m.uses_mm()).map(|l| {
            let lm = match &spline {
                Some(sp) => LevelMax::new(l, |a, b| sp.query(a, b)[3]),
                None => LevelMax::new(l, |a, b| rm.max_alpha(a, b)),
            };
            // The modes that ask it per segment get every pair's answer at once.
            if matches!(m, Mode::Dsmip | Mode::DsmipSimple | Mode::Lmip) {
                lm.with_pairs()
            } else {
                lm
            }
        });
        let level_reach = level_max
            .as_ref()
            .filter(|_| m == Mode::Lmip)
            .map(|l| LevelsReaching::new(l, settings.lmip_threshold));
        let lin_levels = spline
            .as_ref()
            .zip(exact_levels)
            .map(|(sp, l)| dsmip::LinLevels::new(sp.transfer_function().points(), l));
        Ok(Renderer {
            level_reach,
            lin_levels,
            level_max,
            depth: DepthSpline::new(&settings.depth),
            level_table,
            turns,
            rm,
            tf: tf.clone(),
            rmin,
            spline,
            glow,
            extinction,
            settings,
        })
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
            if let (Some((l, table)), Some((pl, pairs))) = (&self.level_table, v.level_pairs.filter(|p| Some(p.0) == s.levels)) {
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
            lv.filter(|l| Some(l.m) == s.levels && l.knots.len() == k && l.lengths.len() == k && l.pixels.len() == n * n)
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
        let pairs = v.level_pairs.filter(|p| Some(p.0) == s.levels);
        if let (true, Some((l, table)), Some((_, pairs))) = (s.mode.uses_mm(), &self.level_table, pairs) {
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
        let s = &self.settings;
        let rm = &self.rm;
        let depth = &self.depth;
        match s.mode {
            Mode::DsmipSimple => {
                let o = self.opacity();
                user.run(true, || dsmip_simple::DsmipSimple::new(rm, o, &self.turns, depth, diameter))
            }
            Mode::Dsmip => {
                let o = self.level_max.as_ref().map(Opacity::Levels);
                match &self.spline {
                    Some(sp) => user.run(true, || dsmip::Dsmip::knots(sp, o, self.lin_levels.as_ref(), depth, diameter)),
                    None => user.run(true, || dsmip::Dsmip::table(rm, o, depth, diameter)),
                }
            }
            Mode::Lmip => {
                let o = self.opacity();
                let r = self.level_reach.as_ref();
                user.run(true, || lmip::Lmip::new(rm, o, r, &self.turns, s.lmip_threshold, s.lmip_prominence))
            }
            Mode::Emission => {
                let g = self.glow.as_ref().expect("built for emission");
                let o = self.opacity();
                user.run(false, || emission::Emission::new(g, o))
            }
            Mode::Absorption => {
                let e = self.extinction.as_ref().expect("built for absorption");
                let o = self.opacity();
                user.run(false, || absorption::Absorption::new(e, o))
            }
            Mode::Average => {
                let e = self.extinction.as_ref().expect("built for average");
                user.run(false, || average::Average::new(e))
            }
            Mode::EmissionAbsorption => match s.integrator {
                Integrator::Exact => user.run(false, || emission_absorption::Exact::new(rm)),
                Integrator::Riemann => {
                    let h = s.riemann_step * diameter;
                    user.run(false, || emission_absorption::Riemann::new(rm.table(), h))
                }
                Integrator::PreIntegrated => {
                    let l = s.preint_length.unwrap_or_else(median);
                    let exact_levels = s.levels.filter(|&l| l <= MAX_LEVELS);
                    let pre = match exact_levels {
                        Some(m) => PreIntegrated2d::on_levels(rm, m, l),
                        None => PreIntegrated2d::new(rm, s.preint_px, l),
                    };
                    let simd = crate::lanes::Simd::detect();
                    user.run(false, || emission_absorption::Pre::new(&pre, exact_levels.is_some(), simd))
                }
            },
            Mode::Mip | Mode::Mop | Mode::Minip => unreachable!("MM modes have no accumulator"),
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
        if let Some((l, table)) = &self.level_table {
            return table.at(level_index(lo, *l), level_index(hi, *l), *l);
        }
        match self.settings.mode {
            Mode::Mip => mip::mip(&self.rm, lo, hi),
            Mode::Mop => mop::mop(&self.rm, lo, hi),
            _ => minip::minip(self.rmin.as_ref().expect("built for minip"), lo, hi),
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
    /// How the `blank` checks ask for the opacity on a scalar range.
    pub(super) fn opacity(&self) -> Opacity<'_> {
        match &self.level_max {
            Some(l) => Opacity::Levels(l),
            None => Opacity::Query(&self.rm),
        }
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
