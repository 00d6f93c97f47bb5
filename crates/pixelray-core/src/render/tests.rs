use super::*;
use crate::geom::{ViewCamera, VolumeBox};
use crate::pri::{cast_view, CastParams, Sampling};
use crate::spline::testing::Rng;
use crate::spline::Simplifier;
use crate::tf::TfPoint;
use crate::volume::Volume;

#[test]
fn sixteen_pixels_counts_and_pairs_are_sorted_out_as_one_by_one() {
    let mut rng = Rng(0x16_5017);
    let pick = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 0.0, -0.0, 0.25, 0.5, 1.0];
    for case in 0..4000 {
        let c: [u32; 16] = std::array::from_fn(|_| (rng.next_u64() % 3) as u32 * (rng.next_u64() % 40) as u32);
        let v: [[f32; 2]; 16] = std::array::from_fn(|_| [pick[(rng.next_u64() % 8) as usize], pick[(rng.next_u64() % 8) as usize]]);
        let bits = |f: &dyn Fn(usize) -> bool| (0..16).fold(0u32, |m, j| m | ((f(j) as u32) << j));
        assert_eq!(no_knots16(&c), bits(&|j| c[j] == 0), "case {case}: {c:?}");
        assert_eq!(at_least_two16(&c), bits(&|j| c[j] >= 2), "case {case}: {c:?}");
        assert_eq!(empty16(&v), bits(&|j| MmPri::is_empty_pixel(v[j])), "case {case}: {v:?}");
    }
}

#[test]
fn four_channels_at_once_are_each_channel_in_8_bits() {
    // Every rounding edge of the 8-bit grid, the ends and past them, and NaN.
    let mut v: Vec<f32> = (0..=255 * 4).map(|i| i as f32 / (255.0 * 4.0)).collect();
    for k in 0..=255 {
        let edge = (k as f32 + 0.5) / 255.0;
        v.extend([edge, f32::from_bits(edge.to_bits() - 1), f32::from_bits(edge.to_bits() + 1)]);
    }
    v.extend([
        -0.0,
        -1e-30,
        -3.0,
        1.0 + 1e-7,
        7.5,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NAN,
        1e-45,
    ]);
    for w in v.chunks(4).chain(v.windows(4).step_by(3)) {
        let c: Rgba = [w[0], w[1], w[2 % w.len()], w[3 % w.len()]];
        assert_eq!(rgba8(c), c.map(to_u8), "{c:?}");
    }
    assert_eq!(rgba8([f32::NAN, 2.0, -1.0, 0.5]), [0, 255, 0, 128]);
}

/// Runs every pixel through the whole traversal and checks that wherever the
/// accumulator calls the pixel blank, the traversal gives exactly clear.
struct BlankCheck<'a> {
    mm: &'a MmPri,
    ls: &'a LsPri,
    what: String,
}

impl AccumulatorUser for BlankCheck<'_> {
    type Out = usize;
    fn run<A: FastPaths, F: Fn() -> A + Sync>(self, _rls_ok: bool, make: F) -> usize {
        let mut blanks = 0;
        for (p, k) in self.ls.per_pixel().into_iter().enumerate() {
            let v = self.mm.values[p];
            // On scalars, and on the pixel's level range as a view keeps it.
            let lv = k.iter().fold([u8::MAX, 0], |[lo, hi], k| {
                let l = crate::tf::levels::level_of(k.s, 256) as u8;
                [lo.min(l), hi.max(l)]
            });
            let on_levels = make().blank(v, KnotRange::Levels(lv, 256));
            let Some(want) = make().blank(v, KnotRange::Knots(k)).or(on_levels).filter(|_| !k.is_empty()) else {
                continue;
            };
            if let Some(c) = on_levels {
                assert_eq!(c, want, "{}: pixel {p}, blank on its level range", self.what);
            }
            blanks += 1;
            let mut acc = make();
            acc.begin(v, k);
            for w in k.windows(2) {
                if !acc.segment(w[0], w[1]) {
                    break;
                }
            }
            // The same to float rounding: a range that ends on the TF's last clear scalar
            // can read a trace (1e-14) of the next table entry.
            let c = acc.finish();
            assert!(
                (0..4).all(|i| (c[i] - want[i]).abs() < 1e-9),
                "{}: pixel {p} ({v:?}) is called {want:?} but is {c:?}",
                self.what
            );
        }
        blanks
    }
}

/// Every pixel walked by the accumulator's batched [`Accumulator::run`], by
/// [`FastPaths::run_levels`] on the knots' byte levels, and segment by segment on the
/// scalars and on the levels: the same colour, bit for bit; and in runs with gaps
/// ([`FastPaths::runs_levels`]) as segment by segment with the gaps.
struct RunCheck<'a> {
    mm: &'a MmPri,
    ls: &'a LsPri,
    what: String,
}

impl AccumulatorUser for RunCheck<'_> {
    type Out = usize;
    fn run<A: FastPaths, F: Fn() -> A + Sync>(self, _rls_ok: bool, make: F) -> usize {
        let mut walked = 0;
        for (p, k) in self.ls.per_pixel().into_iter().enumerate() {
            if k.len() < 2 {
                continue;
            }
            let v = self.mm.values[p];
            let (mut a, mut b, mut c) = (make(), make(), make());
            a.begin(v, k);
            b.begin(v, k);
            let lv: Vec<u8> = k.iter().map(|k| crate::tf::levels::level_of(k.s, 256) as u8).collect();
            let range = lv.iter().fold([u8::MAX, 0], |[lo, hi], &l| [lo.min(l), hi.max(l)]);
            c.begin_levels(v, k, range, 256);
            a.run(k);
            for w in k.windows(2) {
                if !b.segment(w[0], w[1]) {
                    break;
                }
            }
            c.run_levels(k, &lv);
            // The knots here sit exactly on their levels (`q` above).
            let mut e = make();
            e.begin_levels(v, k, range, 256);
            e.run_exact_levels(k, &lv);
            let mut d = make();
            d.begin_levels(v, k, range, 256);
            for (w, l) in k.windows(2).zip(lv.windows(2)) {
                if !d.segment_levels(w[0], w[1], l[0], l[1]) {
                    break;
                }
            }
            // RLS-style runs (gaps at made-up knots, none alone: dsmip weighs a knot
            // alone, the segment walk cannot): the accumulator's walk of the runs against
            // the one segment by segment.
            let st: Vec<u8> = (0..k.len()).map(|i| (i % 7 == 5 && i + 1 < k.len()) as u8).collect();
            let (mut f, mut g) = (make(), make());
            f.begin_levels(v, k, range, 256);
            g.begin_levels(v, k, range, 256);
            f.runs_levels(k, &st, &lv, true);
            for i in 1..k.len() {
                let go = if st[i] != 0 {
                    g.gap()
                } else {
                    g.segment_levels(k[i - 1], k[i], lv[i - 1], lv[i])
                };
                if !go {
                    break;
                }
            }
            assert_eq!(f.finish(), g.finish(), "{}: pixel {p}, RLS-style runs on byte levels", self.what);
            let (ca, cb, cc, cd) = (a.finish(), b.finish(), c.finish(), d.finish());
            assert_eq!(ca, cb, "{}: pixel {p}", self.what);
            assert_eq!(cc, cb, "{}: pixel {p}, on byte levels", self.what);
            assert_eq!(cd, cb, "{}: pixel {p}, segment by segment on byte levels", self.what);
            assert_eq!(e.finish(), cb, "{}: pixel {p}, scalars from the byte levels", self.what);
            walked += 1;
        }
        walked
    }
}

#[test]
fn pair_index_walks_the_upper_triangle_row_by_row() {
    for l in [2usize, 3, 256] {
        let mut k = 0;
        for i in 0..l {
            for j in i..l {
                assert_eq!(pair_index(i, j, l), k, "l {l}: ({i}, {j})");
                k += 1;
            }
        }
        assert_eq!(k, pair_count(l));
    }
}

/// A view of a 20³ volume of waves (`f`'s frequencies along x, y and z) on 8-bit levels,
/// cast at `px`² with `epsilon`, and its camera.
fn wave_view(f: [f32; 3], amp: f32, px: usize, epsilon: f64) -> (ViewCamera, crate::pri::ViewPri) {
    wave_view_on(f, amp, px, epsilon, 255.0)
}

/// [`wave_view`] with its voxels on `steps + 1` levels.
fn wave_view_on(f: [f32; 3], amp: f32, px: usize, epsilon: f64, steps: f32) -> (ViewCamera, crate::pri::ViewPri) {
    let n = 20;
    let mut d = Vec::new();
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let v = 0.5 + amp * ((x as f32 * f[0]).sin() * (y as f32 * f[1]).cos() + 0.3 * (z as f32 * f[2]).sin());
                d.push((v.clamp(0.0, 1.0) * steps).round() / steps);
            }
        }
    }
    let vol = Volume::new(d, [n, n, n], [1.0; 3]).unwrap();
    let cam = ViewCamera::new(VolumeBox::new([n, n, n], [1.0; 3]).unwrap(), [0.3, 0.5, 0.81], None, px).unwrap();
    let p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, epsilon, 8).unwrap();
    let v = cast_view(&vol, &cam, &p).unwrap();
    (cam, v)
}

#[test]
fn batched_runs_equal_segment_by_segment_walks() {
    let (cam, mut v) = wave_view([0.7, 0.45, 0.9], 0.4, 24, 0.01);
    let q = |s: f32| (s * 255.0).round() / 255.0;
    for k in &mut v.ls.knots {
        k.s = q(k.s);
    }
    // Splines long enough for the walks that take 16 segments at a time.
    assert!(
        v.ls.counts.iter().filter(|&&c| c >= 17).count() >= 20,
        "too few splines of 17 knots or more"
    );
    let pt = |s: f32, rgba: [f32; 4]| TfPoint { s, rgba };
    let tf = TransferFunction::new(
        vec![
            pt(0.0, [0.0; 4]),
            pt(0.4, [1.0, 0.2, 0.1, 0.0]),
            pt(0.7, [0.2, 0.9, 0.3, 0.8]),
            pt(1.0, [1.0, 1.0, 0.8, 0.3]),
        ],
        1.5,
    )
    .unwrap();
    for levels in [Some(256), None] {
        for mode in [
            Mode::EmissionAbsorption,
            Mode::Emission,
            Mode::Absorption,
            Mode::Average,
            Mode::Lmip,
            Mode::Dsmip,
            Mode::DsmipSimple,
        ] {
            let mut s = Settings::new(mode);
            s.levels = levels;
            s.lmip_threshold = 0.3;
            let r = Renderer::new(&tf, s).unwrap();
            let what = format!("{mode:?} levels {levels:?}");
            let walked = r.dispatch(
                cam.depth(),
                || 1.0,
                RunCheck {
                    mm: &v.mm,
                    ls: &v.ls,
                    what,
                },
            );
            assert!(walked > 100, "{mode:?}: {walked} pixels");
        }
    }
}

#[test]
fn a_view_renders_alike_with_and_without_its_knot_levels() {
    // With the knots' byte levels, emission–absorption renders eight (AVX2) or sixteen
    // (AVX-512) pixels at a time, sixteen classified at once by their level ranges;
    // without them, pixel by pixel: the same image, bit for bit.
    let (cam, mut v) = wave_view([0.5, 0.35, 0.7], 0.45, 36, 0.005);
    snap_to_levels(&mut v.ls.knots, 256).unwrap();
    let off = knot_offsets(&v.ls.counts, v.ls.image_px, v.ls.tile_px);
    let kl = KnotLevels::new(&v.ls.knots, &v.ls.counts, &off, 256).unwrap();
    // A clear range and a dense one (some rays turn opaque), and a thin TF.
    let tfs = &test_tfs()[..2];
    for tf in tfs {
        for mode in Mode::ALL.iter().copied().filter(|m| !m.uses_mm()) {
            let mut s = Settings::new(mode);
            s.levels = Some(256);
            let r = Renderer::new(tf, s).unwrap();
            let mut with = PriView::new(&v.mm, Some(&v.ls), None, cam.depth());
            with.ls_offsets = Some(&off);
            with.ls_levels = Some(kl.view());
            let mut without = with;
            without.ls_levels = None;
            let (a, b) = (r.render(&with).unwrap(), r.render(&without).unwrap());
            let bits = |img: &[Rgba]| img.iter().map(|c| c.map(f32::to_bits)).collect::<Vec<_>>();
            assert!(a.iter().filter(|c| c[3] > 0.0).count() > 200, "{mode:?}: too few pixels lit");
            assert_eq!(bits(&a), bits(&b), "{mode:?}");
            let (mut a8, mut b8) = (vec![[0u8; 4]; a.len()], vec![[0u8; 4]; a.len()]);
            r.render_into_rgba8(&with, &mut a8).unwrap();
            r.render_into_rgba8(&without, &mut b8).unwrap();
            assert_eq!(a8, b8, "{mode:?}: 8-bit");
            assert_eq!(
                a8,
                a.iter().map(|&c| rgba8(c)).collect::<Vec<_>>(),
                "{mode:?}: 8-bit is the float image rounded"
            );
        }
    }
}

#[test]
fn pixels_their_range_decides_give_the_full_traversals_result() {
    // Scalars on 256 levels (as an 8-bit store holds them), a TF clear below 0.4.
    let n = 22;
    let mut d = Vec::new();
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let r = ((x as f32 - 10.5).powi(2) + (y as f32 - 11.0).powi(2) + (z as f32 - 9.5).powi(2)).sqrt();
                d.push(((1.0 - r / 9.0).clamp(0.0, 1.0) * 255.0).round() / 255.0);
            }
        }
    }
    let vol = Volume::new(d, [n, n, n], [1.0; 3]).unwrap();
    let cam = ViewCamera::new(VolumeBox::new([n, n, n], [1.0; 3]).unwrap(), [0.3, 0.5, 0.81], None, 32).unwrap();
    // Lokovic–Veach places knots up to ε off the samples, some outside the MM range.
    let p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, 0.02, 8).unwrap();
    let mut v = cast_view(&vol, &cam, &p).unwrap();
    let q = |s: f32| (s * 255.0).round() / 255.0;
    for k in &mut v.ls.knots {
        k.s = q(k.s);
    }
    for m in &mut v.mm.values {
        *m = [q(m[0]), q(m[1])];
    }
    let pt = |s: f32, rgba: [f32; 4]| TfPoint { s, rgba };
    let tf = TransferFunction::new(
        vec![pt(0.0, [0.0; 4]), pt(0.4, [1.0, 0.2, 0.1, 0.0]), pt(1.0, [1.0, 1.0, 0.8, 0.9])],
        1.5,
    )
    .unwrap();
    for (mode, integrator) in [
        (Mode::EmissionAbsorption, Integrator::PreIntegrated),
        (Mode::EmissionAbsorption, Integrator::Exact),
        (Mode::Emission, Integrator::PreIntegrated),
        (Mode::Absorption, Integrator::PreIntegrated),
        (Mode::Dsmip, Integrator::PreIntegrated),
        (Mode::DsmipSimple, Integrator::PreIntegrated),
        (Mode::Lmip, Integrator::PreIntegrated),
    ] {
        let mut s = Settings::new(mode);
        s.integrator = integrator;
        s.levels = Some(256);
        let r = Renderer::new(&tf, s).unwrap();
        let blanks = r.dispatch(
            cam.depth(),
            || 1.0,
            BlankCheck {
                mm: &v.mm,
                ls: &v.ls,
                what: format!("{mode:?} {integrator:?}"),
            },
        );
        assert!(blanks > 50, "{mode:?} {integrator:?}: only {blanks} blank pixels");
    }
}

/// TFs of the render tests: a clear range and a dense one, a thin ramp, and a narrow peak
/// (a few levels wide).
fn test_tfs() -> Vec<TransferFunction> {
    let pt = |s: f32, rgba: [f32; 4]| TfPoint { s, rgba };
    vec![
        TransferFunction::new(
            vec![
                pt(0.0, [0.0; 4]),
                pt(0.45, [1.0, 0.3, 0.1, 0.0]),
                pt(0.8, [0.2, 0.9, 0.3, 1.0]),
                pt(1.0, [1.0; 4]),
            ],
            8.0,
        )
        .unwrap(),
        TransferFunction::new(vec![pt(0.0, [0.1, 0.2, 0.3, 0.05]), pt(1.0, [0.9, 0.8, 0.7, 0.2])], 0.5).unwrap(),
        TransferFunction::new(
            vec![
                pt(0.0, [0.0; 4]),
                pt(0.6, [0.0; 4]),
                pt(0.61, [1.0, 0.9, 0.2, 0.9]),
                pt(0.62, [0.0; 4]),
                pt(1.0, [0.0; 4]),
            ],
            4.0,
        )
        .unwrap(),
    ]
}

/// A 16-bit view (scalars on 65,536 levels) and the same view with every scalar, the knots'
/// and the MM-PRI's, on its nearest of 256 levels.
fn sixteen_bit_samples() -> (ViewCamera, ViewSample, ViewSample) {
    let (cam, v) = wave_view_on([0.55, 0.4, 0.75], 0.45, 32, 0.005, 65535.0);
    // As a 16-bit store holds them: clamped to the value range, on 65,536 levels.
    let q16 = |s: f32| (s.clamp(0.0, 1.0) * 65535.0).round() / 65535.0;
    let q8 = |s: f32| crate::tf::levels::level_scalar(crate::tf::levels::level_of(s, 256) as u8, 256);
    let on = |q: &dyn Fn(f32) -> f32| {
        let mut mm = v.mm.clone();
        for p in &mut mm.values {
            if !MmPri::is_empty_pixel(*p) {
                *p = p.map(q);
            }
        }
        let (mut ls, mut rls) = (v.ls.clone(), v.rls.clone());
        for k in ls.knots.iter_mut().chain(rls.knots.iter_mut()) {
            k.s = q(k.s);
        }
        (mm, ls, rls)
    };
    let (mm, ls, rls) = on(&q16);
    let wide = ViewSample::new(mm, Some(ls), Some(rls), cam.depth(), Some(65536)).unwrap();
    let (mm, ls, rls) = on(&|s| q8(q16(s)));
    let snapped = ViewSample::new(mm, Some(ls), Some(rls), cam.depth(), Some(256)).unwrap();
    (cam, wide, snapped)
}

#[test]
fn sixteen_bit_views_render_as_their_scalars_on_256_levels() {
    // The fast paths of a 16-bit view read each scalar as its nearest of 256 levels: in every
    // mode the image is that of the view with its scalars put there, bit for bit; with
    // `exact_scalars` it is the render on the scalars as stored.
    let (_, wide, snapped) = sixteen_bit_samples();
    assert!(wide.ls_levels.as_ref().is_some_and(|l| l.m == 256 && !l.exact) && wide.level_pairs.is_some());
    let bits = |img: &[Rgba]| img.iter().map(|c| c.map(f32::to_bits)).collect::<Vec<_>>();
    for tf in test_tfs() {
        for &mode in Mode::ALL.iter() {
            let mut s = Settings::new(mode);
            s.levels = Some(65536);
            s.lmip_threshold = 0.3;
            let fast = Renderer::new(&tf, s.clone()).unwrap();
            let a = fast.render(&wide.view()).unwrap();
            let mut s8 = s.clone();
            s8.levels = Some(256);
            let b = Renderer::new(&tf, s8).unwrap().render(&snapped.view()).unwrap();
            assert!(a.iter().filter(|c| c[3] > 0.0).count() > 100, "{mode:?}: too few pixels lit");
            assert_eq!(bits(&a), bits(&b), "{mode:?}: the 16-bit view on 256 levels");
            let mut exact = s.clone();
            exact.exact_scalars = true;
            assert_eq!(exact.table_levels(), None);
            let mut plain = s;
            plain.levels = None;
            let (c, d) = (
                Renderer::new(&tf, exact).unwrap().render(&wide.view()).unwrap(),
                Renderer::new(&tf, plain).unwrap().render(&wide.view()).unwrap(),
            );
            assert_eq!(bits(&c), bits(&d), "{mode:?}: exact scalars are the scalars as stored");
        }
    }
}

/// How far `f` (at the table's entries, linear between them) moves over any `δ` of scalar:
/// `max |f(s) − f(s')|` over `|s − s'| ≤ δ`, from windows of entries that cover `δ`.
pub(crate) fn modulus(f: &[f32], delta: f64) -> f32 {
    let w = (delta * (f.len() - 1) as f64).ceil() as usize + 1;
    f.windows(w.min(f.len()))
        .map(|x| x.iter().fold(f32::MIN, |a, &b| a.max(b)) - x.iter().fold(f32::MAX, |a, &b| a.min(b)))
        .fold(0.0, f32::max)
}

#[test]
fn the_snap_to_256_levels_moves_mip_minip_dsmip_and_average_by_the_opacitys_modulus() {
    // A scalar moves by at most δ = 1/510: a result that is a maximum, a minimum or a mean of
    // the opacity along the ray (times weights ≤ 1) moves by at most the opacity's modulus of
    // continuity at δ (docs/render-modes.md).
    let (_, wide, _) = sixteen_bit_samples();
    for tf in test_tfs() {
        for mode in [Mode::Mip, Mode::Minip, Mode::Dsmip, Mode::Average] {
            let mut s = Settings::new(mode);
            s.levels = Some(65536);
            let fast = Renderer::new(&tf, s.clone()).unwrap();
            let alpha: Vec<f32> = fast.range_max().table().rgba.iter().map(|c| c[3]).collect();
            let bound = modulus(&alpha, 1.0 / 510.0) + 1e-5;
            s.exact_scalars = true;
            let (a, b) = (
                fast.render(&wide.view()).unwrap(),
                Renderer::new(&tf, s).unwrap().render(&wide.view()).unwrap(),
            );
            let worst = a.iter().zip(&b).map(|(x, y)| (x[0] - y[0]).abs()).fold(0.0, f32::max);

            assert!(worst <= bound, "{mode:?}: moved {worst} > {bound}");
        }
    }
}

#[test]
fn the_snap_to_256_levels_moves_the_integrals_within_their_bounds() {
    // Integrated exactly on both views (emission and absorption by their running integrals,
    // emission–absorption by the exact integrator), a ray of length L whose scalars move by
    // at most δ = 1/510 changes by at most (docs/render-modes.md, with ρ the density scale
    // and ω(δ) a TF channel's modulus): emission ρ·L·ω(c·a); absorption's opacity
    // 1 − exp(−ρ·L·ω(a)); emission–absorption's colour ρ·L·ω(c·a) + (exp(E) − 1)·C and its
    // opacity exp(E) − 1, E = ρ·L·ω(a).
    let (_, wide, snapped) = sixteen_bit_samples();
    let ls = &wide.ls.as_ref().unwrap().0;
    let length: Vec<f32> = ls.per_pixel().iter().map(|k| k.last().map_or(0.0, |l| l.t - k[0].t)).collect();
    let delta = 1.0 / 510.0;
    for tf in test_tfs() {
        for mode in [Mode::Emission, Mode::Absorption, Mode::EmissionAbsorption] {
            let mut s = Settings::new(mode);
            s.integrator = Integrator::Exact;
            s.levels = Some(65536);
            s.exact_scalars = true;
            let r = Renderer::new(&tf, s.clone()).unwrap();
            let t = r.range_max().table();
            let rho = t.density_scale;
            let a: Vec<f32> = t.rgba.iter().map(|c| c[3]).collect();
            let wa = modulus(&a, delta);
            let wca: Vec<f32> = (0..3)
                .map(|i| modulus(&t.rgba.iter().map(|c| c[i] * c[3]).collect::<Vec<_>>(), delta))
                .collect();
            let (x, y) = (r.render(&wide.view()).unwrap(), {
                s.levels = Some(256);
                Renderer::new(&tf, s).unwrap().render(&snapped.view()).unwrap()
            });
            let mut lit = 0;
            for (p, (c, d)) in x.iter().zip(&y).enumerate() {
                let l = length[p];
                let e = rho * l * wa;
                let bound: [f32; 4] = match mode {
                    Mode::Emission => {
                        let b = [rho * l * wca[0], rho * l * wca[1], rho * l * wca[2]];
                        [b[0], b[1], b[2], b[0].max(b[1]).max(b[2])]
                    }
                    Mode::Absorption => [0.0, 0.0, 0.0, 1.0 - (-e).exp()],
                    _ => {
                        let g = e.exp() - 1.0;
                        [
                            rho * l * wca[0] + g * c[0],
                            rho * l * wca[1] + g * c[1],
                            rho * l * wca[2] + g * c[2],
                            g,
                        ]
                    }
                };
                lit += (c[3] > 0.01) as usize;
                for i in 0..4 {
                    assert!(
                        (c[i] - d[i]).abs() <= bound[i] * 1.001 + 2e-5,
                        "{mode:?}: pixel {p} channel {i}: {c:?} against {d:?}, bound {bound:?}"
                    );
                }
            }
            assert!(lit > 100, "{mode:?}: {lit} pixels lit");
        }
    }
}
