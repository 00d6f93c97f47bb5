use super::*;
use crate::geom::VolumeBox;

/// A volume with constant slabs of two values around a varying core.
fn volume(sp: [f64; 3]) -> Volume {
    let dims = [30, 26, 34];
    let mut d = Vec::with_capacity(30 * 26 * 34);
    for z in 0..34 {
        for y in 0..26 {
            for x in 0..30 {
                let core = (10..20).contains(&x) && (8..18).contains(&y) && (12..22).contains(&z);
                let v = if core {
                    (0.5 + 0.45 * ((x as f32 * 0.9).sin() * (y as f32 * 0.7 + z as f32 * 0.4).cos())).clamp(0.0, 1.0)
                } else if z < 12 {
                    0.0
                } else {
                    0.25
                };
                d.push(v);
            }
        }
    }
    Volume::new(d, dims, sp).unwrap()
}

#[test]
fn stepped_samples_are_the_trilinear_values_at_the_steps() {
    // The vectorised path (where the CPU has one) and the scalar loop give the same bits,
    // for runs of every length and rays leaving the grid (clamped), on a flat volume too.
    let flat = Volume::new((0..30 * 26).map(|i| (i % 7) as f32 / 7.0).collect(), [30, 26, 1], [1.0; 3]).unwrap();
    use proptest::prelude::*;
    let unit = || (-0.5f64..0.5, -0.5f64..0.5, -0.5f64..0.5).prop_map(|(x, y, z)| [x, y, z]);
    let origin = (-5.0f64..35.0, -5.0f64..31.0, -5.0f64..35.0).prop_map(|(x, y, z)| [x, y, z]);
    // A ray (origin, direction), its start and step, and the run of steps k0 ..= k1.
    let rays = (origin, unit(), 0.0f64..1.0, 0.1f64..1.1, 0usize..20, 0usize..40);
    for vol in [volume([1.0, 1.5, 0.8]), flat] {
        crate::testing::check(200, rays.clone(), |(o, d, t_in, h, k0, run)| {
            let ray = Ray {
                o,
                d,
                inv: d.map(|v| 1.0 / v),
            };
            let k1 = k0 + run;
            let (mut fast, mut plain) = (vec![Knot { t: -1.0, s: -1.0 }], vec![Knot { t: -1.0, s: -1.0 }]);
            sample_steps(&vol.sampler(), &ray, t_in, h, k0, k1, &mut fast);
            sample_steps(&vol.sampler().scalar(), &ray, t_in, h, k0, k1, &mut plain);
            prop_assert_eq!(fast.len(), k1 - k0 + 1);
            for (i, (a, b)) in fast.iter().zip(&plain).enumerate().skip(1) {
                let t = t_in + (k0 + i - 1) as f64 * h;
                prop_assert_eq!(a.t.to_bits(), b.t.to_bits());
                prop_assert_eq!(a.s.to_bits(), b.s.to_bits(), "step {}: {:?} vs {:?}", i, a, b);
                prop_assert_eq!((a.t, a.s), (t as f32, vol.sample(ray.at(t))));
            }
            Ok(())
        });
    }
}

#[test]
fn local_maxima_are_the_same_by_lanes_and_one_by_one() {
    // Values on a few levels, so that plateaus and equal neighbours are common.
    crate::testing::check(1200, crate::testing::level_ray(0..60), |kn| {
        let n = kn.len();
        let truth: Vec<u32> = (0..n)
            .filter(|&k| {
                let rising = k == 0 || kn[k - 1].s < kn[k].s;
                let not_after = k + 1 == n || kn[k + 1].s <= kn[k].s;
                n >= 2 && rising && not_after
            })
            .map(|k| k as u32)
            .collect();
        for avx2 in [false, true] {
            let mut cand = Vec::new();
            let m = local_maxima(&kn, &mut cand, avx2 && crate::lanes::avx2());
            if n >= 2 {
                proptest::prop_assert_eq!(&cand[..m], &truth[..], "avx2 {}", avx2);
            }
        }
        Ok(())
    });
}

#[test]
fn first_min3_is_the_first_smallest() {
    for v in [
        [1.0, 2.0, 3.0],
        [2.0, 1.0, 3.0],
        [3.0, 2.0, 1.0],
        [1.0, 1.0, 1.0],
        [2.0, 1.0, 1.0],
        [1.0, 2.0, 1.0],
        [f64::INFINITY, 5.0, f64::INFINITY],
    ] {
        let m = v.iter().cloned().fold(f64::INFINITY, f64::min);
        assert_eq!(first_min3(&v), v.iter().position(|&x| x == m).unwrap(), "{v:?}");
    }
}

#[test]
fn tent_tops_by_lanes_are_the_plain_loops_and_the_tents_of_each_interval() {
    use proptest::prelude::*;
    let rays = prop_oneof![
        crate::testing::ray(),
        crate::testing::ray().prop_map(|k| k[..k.len().min(1)].to_vec())
    ];
    crate::testing::check(300, rays, |kn| {
        let n = kn.len();
        let (mut s1, mut t1, mut s2, mut t2) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        tent_tops(&kn, &mut s1, &mut t1, crate::lanes::avx2());
        tent_tops(&kn, &mut s2, &mut t2, false);
        prop_assert_eq!(
            t1.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            t2.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        prop_assert_eq!(t1.len(), n.saturating_sub(1));
        // Each top, case by case: the secant flanks outside the interval continued into it.
        let slope = |i: usize| (kn[i + 1].s - kn[i].s) / (kn[i + 1].t - kn[i].t);
        for (i, &top) in t1.iter().enumerate() {
            let up = if i > 0 { slope(i - 1) } else { 0.0 };
            let down = if i + 2 < n { -slope(i + 1) } else { 0.0 };
            let (h, si, sj) = (kn[i + 1].t - kn[i].t, kn[i].s, kn[i + 1].s);
            let want = match (up > 0.0, down > 0.0) {
                // The two flanks' lines meet inside the interval, or at its clamped end.
                (true, true) => {
                    let x = ((sj - si + down * h) / (up + down)).clamp(0.0, h);
                    si + up * x
                }
                (true, false) => si + up * h,
                (false, true) => sj + down * h,
                (false, false) => si.max(sj),
            };
            prop_assert!(
                (top - want).abs() <= 1e-6 * want.abs().max(1.0),
                "interval {}: {} vs {}",
                i,
                top,
                want
            );
        }
        Ok(())
    });
}

#[test]
fn cell_critical_points_are_where_the_trilinear_cubic_turns() {
    // Random cells and rays through them: each point found is on the field with zero
    // slope, and no dense sample of the stretch lies outside the ends' and points' range.
    let mut rng = crate::spline::testing::Rng(11);
    let mut found = 0;
    for _ in 0..2000 {
        let corners: [f64; 8] = std::array::from_fn(|_| rng.unit());
        let c = [3usize, 1, 2];
        let d = [rng.unit() - 0.5, rng.unit() - 0.5, rng.unit() - 0.5];
        let o = [c[0] as f64 + rng.unit(), c[1] as f64 + rng.unit(), c[2] as f64 + rng.unit()];
        let ray = Ray {
            o,
            d,
            inv: d.map(|v| 1.0 / v),
        };
        let at = |t: f64| {
            let [u, v, w] = [0, 1, 2].map(|a| o[a] + t * d[a] - c[a] as f64);
            let [c000, c100, c010, c001, c110, c101, c011, c111] = corners;
            let x00 = c000 + (c100 - c000) * u;
            let x10 = c010 + (c110 - c010) * u;
            let x01 = c001 + (c101 - c001) * u;
            let x11 = c011 + (c111 - c011) * u;
            let y0 = x00 + (x10 - x00) * v;
            let y1 = x01 + (x11 - x01) * v;
            y0 + (y1 - y0) * w
        };
        // The stretch inside the unit cell around o.
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for a in 0..3 {
            let (ta, tb) = ((c[a] as f64 - o[a]) / d[a], ((c[a] + 1) as f64 - o[a]) / d[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        let (pts, f) = cell_critical_points(&ray, c, &corners, t0, t1);
        // The cubic is the trilinear scalar along the stretch, both faces included.
        for i in 0..=8 {
            let t = t0 + (t1 - t0) * i as f64 / 8.0;
            assert!((cubic(&f, t - t0) - at(t)).abs() < 1e-9, "cubic {} vs {}", cubic(&f, t - t0), at(t));
        }
        let (mut lo, mut hi) = (at(t0).min(at(t1)), at(t0).max(at(t1)));
        for (t, v) in pts {
            if t.is_finite() {
                found += 1;
                assert!(t > t0 && t < t1);
                assert!((v - at(t)).abs() < 1e-9, "value {v} vs {}", at(t));
                let h = 1e-5 * (t1 - t0);
                let slope = (at(t + h) - at(t - h)) / (2.0 * h);
                let scale = (at(t1) - at(t0)).abs() / (t1 - t0) + 1.0;
                assert!(slope.abs() < 1e-4 * scale, "slope {slope} at a critical point");
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        for i in 0..=200 {
            let v = at(t0 + (t1 - t0) * i as f64 / 200.0);
            assert!(v >= lo - 1e-12 && v <= hi + 1e-12, "{v} outside [{lo}, {hi}]");
        }
    }
    assert!(found > 200, "only {found} critical points in the test");
}

#[test]
fn the_cell_walk_visits_the_cells_along_the_ray_in_order() {
    // Against locating the cell at each stretch's middle, on rays in every direction
    // (axis-parallel and through edges and corners too).
    let vol = volume([1.0, 1.5, 0.8]);
    let ncell = vol.ncell();
    let mut rng = crate::spline::testing::Rng(3);
    let dirs = (0..300).map(|i| match i {
        0 => [1.0, 0.0, 0.0],
        1 => [0.0, -1.0, 0.0],
        2 => [1.0, 1.0, 1.0],
        _ => [rng.unit() - 0.5, rng.unit() - 0.5, rng.unit() - 0.5],
    });
    for d in dirs.collect::<Vec<_>>() {
        let o = [0.5 + 28.0 * rng.unit(), 0.5 + 24.0 * rng.unit(), 0.5 + 32.0 * rng.unit()];
        let o = if d == [1.0, 1.0, 1.0] { [0.0, 0.0, 0.0] } else { o };
        let ray = Ray {
            o,
            d,
            inv: d.map(|v| 1.0 / v),
        };
        let (t0, t1) = (0.0, 6.0 + 10.0 * rng.unit());
        let eps_t = 1e-9 * t1;
        let mut prev = t0;
        let mut n = 0;
        for_cells(&ray, t0, t1, eps_t, ncell, |c, ta, tb| {
            assert!(ta >= prev - 1e-12 && tb > ta && tb <= t1);
            // No stretch of the ray longer than the skipped slivers is left out.
            assert!(ta - prev < 1e-7, "a gap from {prev} to {ta}");
            let (m, _) = cell_after(&ray, 0.5 * (ta + tb), 0.0, ncell, t1);
            assert_eq!(c, m, "cell at t {}", 0.5 * (ta + tb));
            prev = tb;
            n += 1;
            true
        });
        let inside = (0..3).all(|a| {
            let e = ray.o[a] + t1 * ray.d[a];
            e > 0.0 && e < ncell[a] as f64
        });
        if inside {
            assert!(t1 - prev < 1e-7 && n > 0, "the walk ended at {prev}, not {t1}");
        }
    }
}

#[test]
fn block_walk_knots_and_exact_range_match_the_plain_loops() {
    for (dir, sp) in [
        ([0.3, -0.5, 0.8], [1.0, 1.0, 1.0]),
        ([-1.0, 0.2, 0.1], [1.0, 1.5, 0.8]),
        ([0.0, 0.0, 1.0], [1.0; 3]),
    ] {
        let vol = volume(sp);
        assert!(vol.grid().constant.iter().filter(|&&c| c).count() > 10);
        let cam = ViewCamera::new(VolumeBox::new(vol.dims(), sp).unwrap(), dir, None, 40).unwrap();
        let s = Sampling::Uniform { step_vox: 0.5 };
        let h = 0.5 * vol.vbox.min_spacing();
        let g = vol.grid();
        assert!(
            (0..g.leap.len()).any(|b| !g.constant[b] && g.leap[b] > 0),
            "no cube of varying blocks to leap over"
        );
        let (mut all, mut skipped, mut leapt, mut scratch) = (Vec::new(), Vec::new(), Vec::new(), CastScratch::default());
        let mut dropped = 0;
        for iy in 0..40 {
            for ix in 0..40 {
                let e = cast_pixel_mm(
                    &vol,
                    &cam,
                    RayCast::samples(s).with_skip(false),
                    true,
                    ix,
                    iy,
                    &mut all,
                    &mut scratch,
                );
                let Some((ray, t_in, t_out)) = pixel_ray(&vol, &cam, ix, iy) else {
                    assert!(all.is_empty());
                    continue;
                };
                // Without skipping, every step's knot, at its depth, with its trilinear value.
                let kmax = ((t_out - t_in) / h + 1e-9).floor() as usize;
                for (k, kn) in all.iter().take(kmax + 1).enumerate() {
                    let t = t_in + k as f64 * h;
                    assert_eq!(kn.t, t as f32);
                    assert!((kn.s - vol.sample(ray.at(t))).abs() < 1e-5);
                }
                assert!(all.len() == kmax + 1 || all.len() == kmax + 2);
                // The exact range equals the independent cell walk over the whole ray.
                let x = exact_min_max(&vol, &cam, ix, iy, [f32::INFINITY, f32::NEG_INFINITY]);
                assert!((e[0] - x[0]).abs() < 1e-6 && (e[1] - x[1]).abs() < 1e-6, "{e:?} vs {x:?}");
                // Skipping keeps a subset of the knots, and every dropped one lies on the
                // segment between the kept knots around it.
                let es = cast_pixel_mm(&vol, &cam, RayCast::samples(s), true, ix, iy, &mut skipped, &mut scratch);
                assert_eq!(es, e);
                // Without the exact range, the walk leaps over cubes of varying blocks as
                // well: the same knots, skipping or not.
                for (skip, want) in [(true, &skipped), (false, &all)] {
                    cast_pixel_mm(
                        &vol,
                        &cam,
                        RayCast::samples(s).with_skip(skip),
                        false,
                        ix,
                        iy,
                        &mut leapt,
                        &mut scratch,
                    );
                    assert_eq!(&leapt, want, "skip {skip}");
                }
                dropped += all.len() - skipped.len();
                let mut j = 0;
                for k in &all {
                    while skipped[j].t < k.t {
                        j += 1;
                    }
                    if skipped[j].t == k.t {
                        assert_eq!(skipped[j].s, k.s);
                    } else {
                        let (a, b) = (skipped[j - 1], skipped[j]);
                        assert!(a.s == b.s && (k.s - a.s).abs() < 1e-6, "{k:?} not between {a:?} and {b:?}");
                    }
                }
            }
        }
        assert!(dropped > 1000, "skipping dropped only {dropped} knots");
    }
}

/// A 24 × 22 × 26 volume of `f(a, b)`, with `a`, `b` two narrow Gaussian bumps between grid
/// points (coarse steps pass over their tops), and a 48² camera across both.
fn two_bumps(f: impl Fn(f32, f32) -> f32) -> (Volume, ViewCamera) {
    let dims = [24, 22, 26];
    let mut d = Vec::new();
    for z in 0..26 {
        for y in 0..22 {
            for x in 0..24 {
                let b = |cx: f32, cy: f32, cz: f32| {
                    (-((x as f32 - cx).powi(2) + (y as f32 - cy).powi(2) + (z as f32 - cz).powi(2)) / 4.0).exp()
                };
                d.push(f(b(8.3, 9.6, 11.2), b(15.7, 12.4, 14.9)));
            }
        }
    }
    let vol = Volume::new(d, dims, [1.0; 3]).unwrap();
    let cam = ViewCamera::new(VolumeBox::new(dims, [1.0; 3]).unwrap(), [0.37, -0.61, 0.7], None, 48).unwrap();
    (vol, cam)
}

#[test]
fn peak_knots_lie_on_the_field_and_reach_the_peaks_the_steps_miss() {
    // Narrow bumps between grid points: coarse steps cut their tops off.
    let (vol, cam) = two_bumps(|a, b| (0.8 * a + 0.6 * b).min(1.0));
    let s = Sampling::Uniform { step_vox: 1.0 };
    let tol = 0.005f32;
    let (mut plain, mut peaks) = (Vec::new(), Vec::new());
    let (mut missed_plain, mut missed_peaks, mut rays) = (0, 0, 0);
    for iy in 0..48 {
        for ix in 0..48 {
            cast_pixel(&vol, &cam, RayCast::samples(s), ix, iy, &mut plain);
            cast_pixel(&vol, &cam, RayCast::samples(s).with_peaks(Some(tol)), ix, iy, &mut peaks);
            let Some((ray, _, _)) = pixel_ray(&vol, &cam, ix, iy) else {
                continue;
            };
            assert!(peaks.windows(2).all(|w| w[0].t < w[1].t), "knots out of order");
            // Every sample is kept, and every added knot is a point of the field.
            let mut j = 0;
            for k in &peaks {
                if j < plain.len() && plain[j] == *k {
                    j += 1;
                } else {
                    assert!((k.s - vol.sample(ray.at(k.t as f64))).abs() < 1e-4, "{k:?} is off the field");
                }
            }
            assert_eq!(j, plain.len(), "a sample was lost");
            let top = exact_min_max(&vol, &cam, ix, iy, [f32::INFINITY, f32::NEG_INFINITY])[1];
            if top < 0.1 {
                continue;
            }
            rays += 1;
            let max = |k: &[Knot]| k.iter().map(|k| k.s).fold(f32::MIN, f32::max);
            missed_plain += (top - max(&plain) > tol) as usize;
            missed_peaks += (top - max(&peaks) > tol) as usize;
        }
    }
    assert!(
        rays > 50 && missed_plain > rays / 4,
        "the test must have peaks the steps miss ({missed_plain} of {rays})"
    );
    assert!(
        missed_peaks * 20 < missed_plain,
        "peaks still missed on {missed_peaks} of {rays} rays (steps alone: {missed_plain})"
    );
}

#[test]
fn the_peak_beside_the_highest_sample_is_always_found() {
    // Single bright voxels over a noisy background: their trilinear peaks are kinks, which
    // coarse steps cut and the secant screen can pass over. Where the ray's maximum lies
    // beside its highest sample, the knots reach it.
    let dims = [20, 18, 22];
    let mut rng = crate::spline::testing::Rng(99);
    let d: Vec<f32> = (0..dims[0] * dims[1] * dims[2])
        .map(|_| {
            if rng.unit() < 0.01 {
                0.7 + 0.3 * rng.unit() as f32
            } else {
                0.3 * rng.unit() as f32
            }
        })
        .collect();
    let vol = Volume::new(d, dims, [1.0; 3]).unwrap();
    let cam = ViewCamera::new(VolumeBox::new(dims, [1.0; 3]).unwrap(), [0.41, -0.58, 0.7], None, 40).unwrap();
    let s = Sampling::Uniform { step_vox: 1.0 };
    let tol = 0.005f32;
    let (mut plain, mut peaks) = (Vec::new(), Vec::new());
    let (mut beside, mut cut) = (0, 0);
    for iy in 0..40 {
        for ix in 0..40 {
            cast_pixel(&vol, &cam, RayCast::samples(s), ix, iy, &mut plain);
            cast_pixel(&vol, &cam, RayCast::samples(s).with_peaks(Some(tol)), ix, iy, &mut peaks);
            let Some((ray, t_in, t_out)) = pixel_ray(&vol, &cam, ix, iy) else {
                continue;
            };
            let eps_t = 1e-9 * (t_out - t_in).max(1.0);
            let Some((tm, vm)) = peak_between(&vol, &ray, t_in, t_out, eps_t, f64::NEG_INFINITY) else {
                continue;
            };
            let k = (0..plain.len()).fold(0, |b, i| if plain[i].s > plain[b].s { i } else { b });
            let (ta, tb) = (plain[k.saturating_sub(1)].t as f64, plain[(k + 1).min(plain.len() - 1)].t as f64);
            if tm > ta && tm < tb {
                beside += 1;
                cut += (vm as f32 - plain[k].s > 0.05) as usize;
                let got = peaks.iter().map(|k| k.s).fold(f32::MIN, f32::max);
                assert!(got >= vm as f32 - tol - 1e-6, "pixel ({ix}, {iy}): knots reach {got}, the ray {vm}");
            }
        }
    }
    assert!(
        beside > 400 && cut > 50,
        "the test must have cut peaks beside the top samples ({cut} of {beside})"
    );
}

#[test]
fn the_mm_min_reaches_the_valleys_the_steps_miss() {
    // Narrow dark dips in a bright field: coarse steps pass over their bottoms, and the
    // MM-PRI's min (MinIP) gets the valley search the max gets from the peaks.
    let (vol, cam) = two_bumps(|a, b| (0.9 - 0.8 * a - 0.6 * b).max(0.0));
    let rc = RayCast::samples(Sampling::Uniform { step_vox: 1.0 });
    let mut scratch = CastScratch::default();
    let (mut k, mut rays, mut missed_plain, mut missed) = (Vec::new(), 0, 0, 0);
    for iy in 0..48 {
        for ix in 0..48 {
            let plain = cast_pixel_mm(&vol, &cam, rc, false, ix, iy, &mut k, &mut scratch);
            let mm = cast_pixel_mm(&vol, &cam, rc.with_peaks(Some(0.005)), false, ix, iy, &mut k, &mut scratch);
            let exact = exact_min_max(&vol, &cam, ix, iy, [f32::INFINITY, f32::NEG_INFINITY]);
            if exact[0] > exact[1] || exact[0] > 0.8 {
                continue;
            }
            rays += 1;
            assert!(
                mm[0] >= exact[0] - 1e-5,
                "pixel ({ix}, {iy}): min {} below the field's {}",
                mm[0],
                exact[0]
            );
            assert!(mm[0] <= plain[0], "the search only lowers the min");
            missed_plain += (plain[0] - exact[0] > 0.005) as usize;
            missed += (mm[0] - exact[0] > 0.005) as usize;
        }
    }
    assert!(
        rays > 50 && missed_plain > rays / 4,
        "the test must have valleys the steps miss ({missed_plain} of {rays})"
    );
    assert!(
        missed * 20 < missed_plain,
        "valleys still missed on {missed} of {rays} rays (steps alone: {missed_plain})"
    );
}

#[test]
fn the_mm_max_reaches_the_peaks_below_the_knot_tolerance() {
    // Low bumps: their tops rise above the samples by less than a coarse tolerance, so no peak
    // knot comes, and the MM-PRI's max is widened to them all the same.
    let (vol, cam) = two_bumps(|a, b| 0.2 + 0.1 * a + 0.08 * b);
    let rc = RayCast::samples(Sampling::Uniform { step_vox: 1.0 }).with_peaks(Some(0.05));
    let mut scratch = CastScratch::default();
    let (mut k, mut rays, mut missed_knots, mut missed) = (Vec::new(), 0, 0, 0);
    for iy in 0..48 {
        for ix in 0..48 {
            let mm = cast_pixel_mm(&vol, &cam, rc, false, ix, iy, &mut k, &mut scratch);
            let exact = exact_min_max(&vol, &cam, ix, iy, [f32::INFINITY, f32::NEG_INFINITY]);
            if exact[0] > exact[1] || exact[1] < 0.205 {
                continue;
            }
            rays += 1;
            let knots = k.iter().map(|q| q.s).fold(f32::MIN, f32::max);
            assert!(
                mm[1] <= exact[1] + 1e-5 && mm[1] >= knots,
                "pixel ({ix}, {iy}): max {} (knots {knots}, field {})",
                mm[1],
                exact[1]
            );
            missed_knots += (exact[1] - knots > 1e-3) as usize;
            missed += (exact[1] - mm[1] > 1e-3) as usize;
        }
    }
    assert!(
        rays > 50 && missed_knots > rays / 8,
        "the test must have peaks the knots miss ({missed_knots} of {rays})"
    );
    assert!(
        missed * 20 < missed_knots,
        "peaks still missed on {missed} of {rays} rays (knots alone: {missed_knots})"
    );
}
