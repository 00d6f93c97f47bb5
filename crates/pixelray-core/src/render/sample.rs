//! [`ViewSample`]: one view sample's PRIs owned, with everything a render derives from them
//! that does not depend on the TF (knot offsets, the median segment length, and on few scalar
//! levels the knots snapped to their levels, the MM-PRI's level pairs and each knot's level):
//! made once per view, so that a TF edit only rebuilds tables.

use super::*;

/// One view sample, as a client keeps it between TF edits.
#[derive(Debug, Clone)]
pub struct ViewSample {
    pub mm: MmPri,
    /// The LS-PRI and its knot offsets ([`knot_offsets`]).
    pub ls: Option<(LsPri, Vec<u64>)>,
    pub rls: Option<(RlsPri, Vec<u64>)>,
    /// Bounding-sphere diameter (world units).
    pub diameter: f64,
    /// Every scalar is a multiple of `1 / (levels − 1)` (8-bit stores: 256).
    pub levels: Option<usize>,
    /// The [`median_segment_length`] (the pre-integration reference), once per view.
    pub segment_length: Option<f64>,
    /// On the [`table_levels`] of `levels`: the MM-PRI's [`level_pairs`] and the LS- and
    /// RLS-PRI knots' [`KnotLevels`].
    pub level_pairs: Option<Vec<u32>>,
    pub ls_levels: Option<KnotLevels>,
    pub rls_levels: Option<KnotLevels>,
    /// Without a given RLS-PRI: the one derived from the LS-PRI ([`RlsPri::of_ls`]) with its
    /// offsets and levels, made by the first render that reads it ([`ViewSample::view_for`]).
    derived: std::sync::OnceLock<(RlsPri, Vec<u64>, Option<KnotLevels>)>,
}

impl ViewSample {
    /// The sample of `mm` and, where given, its LS- and RLS-PRI (on the same image and tiles),
    /// in a bounding sphere of `diameter`. With `levels` ≤ [`MAX_LEVELS`] the knots' scalars are
    /// put exactly on their levels (a decoded store's can sit a float step off), so that the
    /// renders on those levels may read them from bytes; with more levels (16-bit stores)
    /// they are kept as they are, and their level indexes made on [`MAX_LEVELS`] levels
    /// ([`table_levels`]).
    pub fn new(mm: MmPri, ls: Option<LsPri>, rls: Option<RlsPri>, diameter: f64, levels: Option<usize>) -> Result<Self> {
        if !(diameter.is_finite() && diameter > 0.0) {
            return Err(Error::InvalidParameter(format!("diameter {diameter} must be > 0")));
        }
        let n = mm.image_px;
        for (what, img) in [("LS", ls.as_ref().map(|l| l.image_px)), ("RLS", rls.as_ref().map(|r| r.image_px))] {
            if img.is_some_and(|m| m != n) {
                return Err(Error::InvalidParameter(format!(
                    "the {what}-PRI is not of the MM-PRI's image ({n} px)"
                )));
            }
        }
        if let Some(r) = &rls {
            if r.run_start.len() != r.knots.len() {
                return Err(Error::InvalidParameter("the RLS-PRI needs one run-start flag per knot".into()));
            }
        }
        let few = table_levels(levels);
        let ls = ls.map(|l| {
            let off = knot_offsets(&l.counts, n, l.tile_px);
            (l, off)
        });
        let rls = rls.map(|r| {
            let off = knot_offsets(&r.counts, n, r.tile_px);
            (r, off)
        });
        let segment_length = ls.as_ref().map(|(l, _)| median_segment_length(l, diameter));
        let level_pairs = few.map(|l| level_pairs(&mm, l)).transpose()?;
        let (mut ls, mut rls) = (ls, rls);
        let mut ls_levels = few
            .zip(ls.as_ref())
            .map(|(l, x)| KnotLevels::new(&x.0.knots, &x.0.counts, &x.1, l))
            .transpose()?;
        let mut rls_levels = few
            .zip(rls.as_ref())
            .map(|(l, x)| KnotLevels::new(&x.0.knots, &x.0.counts, &x.1, l))
            .transpose()?;
        // On few levels, the knots put exactly on the levels just found (which that leaves
        // as they are): the snap costs a pass only where a decode left them a float step off.
        if levels.is_some_and(|l| l <= MAX_LEVELS) {
            for (knots, kl) in [
                (ls.as_mut().map(|x| &mut x.0.knots), ls_levels.as_mut()),
                (rls.as_mut().map(|x| &mut x.0.knots), rls_levels.as_mut()),
            ] {
                if let (Some(k), Some(kl)) = (knots, kl) {
                    kl.snap(k);
                }
            }
        }
        Ok(ViewSample {
            mm,
            ls,
            rls,
            diameter,
            levels,
            segment_length,
            level_pairs,
            ls_levels,
            rls_levels,
            derived: std::sync::OnceLock::new(),
        })
    }

    /// [`ViewSample::view`] for a render that reads the RLS-PRI where `rls` (a
    /// [`Renderer::reads_rls`]): without a given RLS-PRI, the one derived from the LS-PRI, made
    /// once (a store of format version 2 holds no RLS-PRI; docs/store-format.md).
    pub fn view_for(&self, rls: bool) -> PriView<'_> {
        let mut v = self.view();
        if !rls || self.rls.is_some() {
            return v;
        }
        let Some((ls, _)) = &self.ls else { return v };
        let (r, off, lv) = self.derived.get_or_init(|| {
            let r = RlsPri::of_ls(ls);
            let off = knot_offsets(&r.counts, r.image_px, r.tile_px);
            // The derived knots are the LS knots (on their levels already) and crossings of
            // those levels, so they sit on levels too: no snap is needed.
            let lv = table_levels(self.levels).and_then(|l| KnotLevels::new(&r.knots, &r.counts, &off, l).ok());
            (r, off, lv)
        });
        v.rls = Some(r);
        v.rls_offsets = Some(&off[..]);
        v.rls_levels = lv.as_ref().map(KnotLevels::view);
        v
    }

    /// The sample as a renderer reads it, with everything it keeps.
    pub fn view(&self) -> PriView<'_> {
        let mut v = PriView::new(
            &self.mm,
            self.ls.as_ref().map(|x| &x.0),
            self.rls.as_ref().map(|x| &x.0),
            self.diameter,
        );
        v.ls_offsets = self.ls.as_ref().map(|x| &x.1[..]);
        v.rls_offsets = self.rls.as_ref().map(|x| &x.1[..]);
        v.segment_length = self.segment_length;
        v.level_pairs = self.level_pairs.as_deref().zip(table_levels(self.levels)).map(|(p, l)| (l, p));
        v.ls_levels = self.ls_levels.as_ref().map(KnotLevels::view);
        v.rls_levels = self.rls_levels.as_ref().map(KnotLevels::view);
        v
    }

    /// Its LS-PRI, or an error naming what needs it.
    pub fn ls_pri(&self, what: &str) -> Result<&LsPri> {
        self.ls
            .as_ref()
            .map(|x| &x.0)
            .ok_or_else(|| Error::InvalidParameter(format!("{what} need the view sample's LS-PRI (load it with splines)")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pris(n: usize) -> (MmPri, LsPri, RlsPri) {
        let counts: Vec<u32> = (0..n * n).map(|p| (p % 3) as u32).collect();
        let mut knots = Vec::new();
        for &c in &counts {
            for k in 0..c {
                knots.push(Knot {
                    t: k as f32,
                    s: (k as f32 * 0.3 + 0.1) * (254.0 / 255.0) + 0.001,
                });
            }
        }
        let mm = MmPri {
            image_px: n,
            values: vec![[0.1, 0.7]; n * n],
        };
        let ls = LsPri::new(n, 2, counts.clone(), knots.clone()).unwrap();
        let rls = RlsPri {
            image_px: n,
            tile_px: 2,
            counts,
            run_start: vec![0; knots.len()],
            knots,
        };
        (mm, ls, rls)
    }

    #[test]
    fn a_sample_keeps_what_renders_derive_and_hands_it_to_its_view() {
        let (mm, ls, rls) = pris(4);
        let s = ViewSample::new(mm.clone(), Some(ls.clone()), Some(rls.clone()), 10.0, Some(256)).unwrap();
        let v = s.view();
        assert_eq!(v.ls_offsets.unwrap(), &knot_offsets(&ls.counts, 4, 2)[..]);
        assert!(v.rls_offsets.is_some() && v.segment_length.is_some());
        assert_eq!(v.level_pairs.map(|(l, _)| l), Some(256));
        assert!(v.ls_levels.is_some() && v.rls_levels.is_some());
        // On 256 levels the knots sit exactly on their levels.
        for k in &s.ls.as_ref().unwrap().0.knots {
            assert_eq!((k.s * 255.0).round() / 255.0, k.s);
        }
        // Without levels: nothing level-based is kept, the knots are as given.
        let plain = ViewSample::new(mm.clone(), Some(ls.clone()), None, 10.0, None).unwrap();
        assert!(plain.view().level_pairs.is_none() && plain.view().ls_levels.is_none());
        assert_eq!(plain.ls.as_ref().unwrap().0.knots, ls.knots);
        assert!(plain.ls_pri("slabs").is_ok() && ViewSample::new(mm.clone(), None, None, 1.0, None).unwrap().ls_pri("slabs").is_err());
    }

    #[test]
    fn a_sample_without_its_rls_pri_derives_it_for_the_renders_that_read_it() {
        let (mm, ls, _) = pris(4);
        let s = ViewSample::new(mm, Some(ls.clone()), None, 10.0, Some(256)).unwrap();
        assert!(s.view().rls.is_none() && s.view_for(false).rls.is_none());
        let v = s.view_for(true);
        assert_eq!(v.rls.unwrap(), &RlsPri::of_ls(&s.ls.as_ref().unwrap().0));
        assert_eq!(v.rls_offsets.unwrap(), &knot_offsets(&v.rls.unwrap().counts, 4, 2)[..]);
        assert!(v.rls_levels.is_some());
    }

    #[test]
    fn bad_samples_are_errors() {
        let (mm, ls, mut rls) = pris(4);
        assert!(ViewSample::new(mm.clone(), None, None, 0.0, None).is_err());
        assert!(ViewSample::new(mm.clone(), None, None, f64::NAN, None).is_err());
        let (_, other, _) = pris(6);
        assert!(ViewSample::new(mm.clone(), Some(other), None, 1.0, None).is_err());
        rls.run_start.pop();
        assert!(ViewSample::new(mm, Some(ls), Some(rls), 1.0, None).is_err());
    }
}
