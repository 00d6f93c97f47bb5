use super::*;
use crate::spline::testing::Rng;
use crate::testing::{check, table};
use crate::tf::testing::random_table;
use crate::tf::{TableKind, TieRule};
use proptest::prelude::*;

#[test]
fn pair_places_every_level_pair_once() {
    let mut seen = vec![false; PAIRS];
    for i in 0..=255u8 {
        for j in 0..=255u8 {
            assert!(!std::mem::replace(&mut seen[pair(i, j)], true), "({i}, {j})");
        }
    }
    // Neighbouring pairs on one diagonal are neighbours in the table.
    assert_eq!(pair(10, 13) + 1, pair(11, 14));
    assert_eq!(pair(14, 11) + 1, pair(15, 12));
}

#[test]
fn exp_neg_is_within_float_rounding_of_exp() {
    // Relative: 3e-7, plus the rounding of `x · log2 e` in single precision (up to 1e-7 · x).
    for k in 0..200_000 {
        let x = k as f32 * 87.0 / 200_000.0;
        let want = (-(x as f64)).exp();
        let err = (exp_neg(x) as f64 - want).abs() / want;
        assert!(err < 3e-7 + 1e-7 * x as f64, "exp(-{x}): relative error {err}");
    }
    assert_eq!(exp_neg(0.0), 1.0);
    assert!(exp_neg(1e4) <= (-87.0f64).exp() as f32 * 1.0001);
}

#[test]
fn clear_ranges_equal_range_max_queries() {
    check(40, table(256..257), |table| {
        let rm = RangeMaxTable::new(table, TieRule::Smaller, TableKind::Sparse).unwrap();
        for m in [2usize, 17, 256] {
            let cr = ClearRanges::new(&rm, m);
            let g = |i: usize| i as f32 / (m - 1) as f32;
            for i in 0..m {
                for j in 0..m {
                    let want = rm.max_alpha(g(i.min(j)), g(i.max(j))) <= 0.0;
                    prop_assert_eq!(cr.clear(i, j), want, "m {} ({}, {})", m, i, j);
                    if m == 256 {
                        prop_assert_eq!(clear_bytes(cr.bytes(), i as u8, j as u8), want);
                    }
                }
            }
        }
        Ok(())
    });
}

#[test]
fn snapped_knots_sit_exactly_on_their_levels() {
    // A store's decoding, `code × (1 / 255)`, is a float step off `code / 255` for many codes.
    let mut k: Vec<Knot> = (0..=255u32)
        .map(|c| Knot {
            t: c as f32,
            s: c as f32 * (1.0f32 / 255.0),
        })
        .collect();
    let counts = vec![256u32];
    let before = KnotLevels::new(&k, &counts, &[0], 256).unwrap();
    assert!(!before.exact, "every decoded code already on its level");
    snap_to_levels(&mut k, 256).unwrap();
    let after = KnotLevels::new(&k, &counts, &[0], 256).unwrap();
    assert!(after.exact);
    assert_eq!(after.knots, before.knots);
    assert_eq!(after.pixels, vec![[0, 255]]);
    for (c, k) in k.iter().enumerate() {
        assert_eq!(k.s, c as f32 / 255.0);
    }
    assert!(snap_to_levels(&mut k, 1).is_err());
}

#[test]
fn a_views_knot_levels_are_its_knots_levels_lengths_and_ranges_across_tasks() {
    // More knots than one parallel task holds, pixels straddling the tasks' seams.
    let counts: Vec<u32> = (0..16000u32).map(|p| (p * 37) % 29).collect();
    let n: usize = counts.iter().map(|&c| c as usize).sum();
    assert!(n > 3 * LEVEL_CHUNK);
    let k: Vec<Knot> = (0..n)
        .map(|x| Knot {
            t: (x as f32).sqrt() * 3.0,
            s: ((x * 7919) % 1000) as f32 / 999.0,
        })
        .collect();
    let off: Vec<u64> = counts
        .iter()
        .scan(0u64, |a, &c| Some(std::mem::replace(a, *a + c as u64)))
        .collect();
    let kl = KnotLevels::new(&k, &counts, &off, 256).unwrap();
    assert_eq!(kl.knots, knot_levels(&k, 256).unwrap());
    assert!(!kl.exact);
    for x in 0..n {
        let want = if x == 0 { 0 } else { length_code(k[x].t - k[x - 1].t) };
        assert_eq!(kl.lengths[x], want, "knot {x}");
    }
    for (p, (&c, &o)) in counts.iter().zip(&off).enumerate() {
        let l = &kl.knots[o as usize..o as usize + c as usize];
        let want = l.iter().fold([u8::MAX, 0], |[lo, hi], &v| [lo.min(v), hi.max(v)]);
        assert_eq!(kl.pixels[p], want, "pixel {p}");
    }
    let mut snapped = k.clone();
    snap_to_levels(&mut snapped, 256).unwrap();
    assert!(KnotLevels::new(&snapped, &counts, &off, 256).unwrap().exact);
    // Snapping from the levels found is the same snap, and leaves the levels as they are.
    let (mut again, mut kl2) = (k.clone(), kl.clone());
    kl2.snap(&mut again);
    assert!(kl2.exact && again == snapped && kl2.knots == kl.knots && kl2.lengths == kl.lengths);
    assert!(KnotLevels::new(&k, &counts, &off, 257).is_err());
}

/// A random TF, most often with clear stretches (opacities cut to zero below a level).
fn clear_stretches(rng: &mut Rng) -> RangeMaxTable {
    let mut table = random_table(rng, 256);
    let cut = (rng.next_u64() % 100) as f32 / 100.0;
    for c in table.rgba.iter_mut() {
        if c[3] < cut {
            c[3] = 0.0;
        }
    }
    RangeMaxTable::new(table, TieRule::Smaller, TableKind::Sparse).unwrap()
}

#[test]
fn length_codes_keep_eleven_significant_bits() {
    let mut rng = Rng(0x1e_9c0d);
    let mut last = (0.0f32, 0u16);
    let mut lengths: Vec<f32> = (0..20_000).map(|_| (2.0f32).powf(rng.unit() as f32 * 62.9 - 31.0)).collect();
    // Every power of two in range, and the values halfway between two codes' lengths.
    lengths.extend((-31..=31).map(|e| (2.0f32).powi(e)));
    lengths.extend((0..1024).map(|f| (1.0 + (f as f32 + 0.5) / 1024.0) * 0.75));
    lengths.sort_by(f32::total_cmp);
    for l in lengths {
        let code = length_code(l);
        let back = length_of_code(code);
        assert!(
            code != 0 && (back - l).abs() <= l * (0.5f32).powi(11),
            "{l}: code {code} gives {back}"
        );
        assert_eq!(back, length_bits(code) * LENGTH_CODE_SCALE, "{l}");
        // Longer lengths never get smaller codes.
        assert!(l < last.0 || code >= last.1, "{l} after {}", last.0);
        last = (l, code);
    }
    for l in [0.0, -1.0, f32::NAN, 1e-12, f32::MIN_POSITIVE, (0.5f32).powi(32)] {
        assert_eq!(length_code(l), 0, "{l}");
    }
    assert_eq!(length_of_code(0), 0.0);
    for l in [1e12, f32::MAX, f32::INFINITY] {
        assert_eq!(length_code(l), u16::MAX, "{l}");
    }
}

#[test]
fn clear_intervals_give_the_clear_test_of_every_pair() {
    let mut rng = Rng(0xc1ea);
    let mut seen = 0;
    for case in 0..200 {
        let rm = clear_stretches(&mut rng);
        let cr = ClearRanges::new(&rm, 256);
        let Some(iv) = cr.intervals() else { continue };
        seen += 1;
        let mut w = [0u8; 17];
        for _ in 0..400 {
            for v in w.iter_mut() {
                *v = (rng.next_u64() % 256) as u8;
            }
            let nc = iv.not_clear16(&w);
            let bits = iv.not_clear_mask16(&w);
            // The same pairs as ranges, sixteen at a time.
            let ranges: [[u8; 2]; 16] = std::array::from_fn(|j| [w[j].min(w[j + 1]), w[j].max(w[j + 1])]);
            let by_range = iv.mask16().not_clear_ranges(&ranges);
            for j in 0..16 {
                let want = !clear_bytes(cr.bytes(), w[j], w[j + 1]);
                assert_eq!(nc[j] == 1, want, "case {case} ({}, {})", w[j], w[j + 1]);
                assert_eq!(bits >> j & 1 == 1, want, "case {case} ({}, {}): mask", w[j], w[j + 1]);
                assert_eq!(by_range >> j & 1 == 1, want, "case {case} {:?}: ranges", ranges[j]);
            }
            assert_eq!(bits >> 16, 0);
            assert_eq!(by_range >> 16, 0);
        }
        for i in 0..=255u8 {
            for j in 0..=255u8 {
                let mut w = [i; 17];
                w[1] = j;
                assert_eq!(
                    iv.not_clear16(&w)[0] == 0,
                    cr.clear(i as usize, j as usize),
                    "case {case} ({i}, {j})"
                );
                assert_eq!(
                    iv.not_clear_mask16(&w) & 1 == 0,
                    cr.clear(i as usize, j as usize),
                    "case {case} ({i}, {j}): mask"
                );
            }
        }
    }
    assert!(seen > 50, "only {seen} TFs with few clear intervals");
}

#[test]
fn level_range17_is_the_smallest_and_largest_level() {
    // Windows of bytes within a spread of a base level (wrapping past 255).
    let window = (0u16..256, 1u16..257)
        .prop_flat_map(|(base, spread)| prop::array::uniform17(0..spread).prop_map(move |w| w.map(|v| ((base + v) % 256) as u8)));
    check(20_000, window, |w| {
        let want = (*w.iter().min().unwrap(), *w.iter().max().unwrap());
        prop_assert_eq!(level_range17(&w), want, "{:?}", w);
        Ok(())
    });
    for case in 0..2000u64 {
        let w: [u8; 16] = std::array::from_fn(|j| ((case >> (j % 11)) & 1) as u8 * (j as u8 + 1));
        let want = (0..16).fold(0u32, |m, j| m | (((w[j] != 0) as u32) << j));
        assert_eq!(set16(&w), want, "case {case}: {w:?}");
    }
    let mut w = [7u8; 17];
    w[16] = 200; // the last byte (only in the second load) counts
    w[0] = 1; // and the first (only in the first)
    assert_eq!(level_range17(&w), (1, 200));
}

#[test]
fn clear_cells_are_the_ranges_whose_largest_opacity_is_zero() {
    let mut rng = Rng(0xce11);
    let mut seen = 0;
    for case in 0..120 {
        let rm = clear_stretches(&mut rng);
        for m in [2usize, 40, 256] {
            let lm = LevelMax::new(m, |a, b| rm.max_alpha(a, b));
            let Some(iv) = lm.clear_cells() else { continue };
            seen += (iv.lo[0] <= iv.hi[0]) as usize;
            let mask = iv.mask16();
            let inside = |lo: u8, hi: u8| (0..CLEAR_INTERVALS).any(|k| lo >= iv.lo[k] && hi <= iv.hi[k]);
            for lo in 0..m as u8 {
                for hi in lo..m as u8 {
                    let clear = lm.max(lo, hi) <= 0.0;
                    // In an interval: clear. A clear range of two levels or more: in one.
                    if inside(lo, hi) {
                        assert!(clear, "case {case} m {m} [{lo}, {hi}] in {iv:?}");
                    } else if lo < hi {
                        assert!(!clear, "case {case} m {m} [{lo}, {hi}] clear, not in {iv:?}");
                    }
                    let r = [[lo, hi]; 16];
                    assert_eq!(mask.not_clear_ranges(&r) == 0, inside(lo, hi), "case {case} m {m} [{lo}, {hi}]");
                }
            }
        }
    }
    assert!(seen > 100, "{seen} TFs with clear cells");
}

#[test]
fn level_max_equals_the_range_max_query() {
    let windows = prop::collection::vec((prop::array::uniform17(any::<u8>()), -0.1f32..1.1, 0.0f32..0.5), 100);
    check(
        30,
        (prop_oneof![table(256..257), table(1000..1001)], windows),
        |(table, windows)| {
            let rm = RangeMaxTable::new(table, TieRule::Smaller, TableKind::Sparse).unwrap();
            for m in [2usize, 17, 256] {
                let lm = LevelMax::new(m, |a, b| rm.max_alpha(a, b));
                let with_pairs = lm.clone().with_pairs();
                // Sixteen segments' tests at once, as one by one.
                for (w, d, best) in &windows {
                    let w = w.map(|v| (v as usize % m) as u8);
                    let want = (0..16).fold(0u32, |b, j| b | ((lm.max(w[j], w[j + 1]) * d > *best) as u32) << j);
                    match with_pairs.beats16(&w, *d, *best) {
                        Some(got) => prop_assert_eq!(got, want, "m {} {:?}", m, w),
                        None => prop_assert!(!crate::lanes::avx2()),
                    }
                    prop_assert_eq!(lm.beats16(&w, *d, *best), None);
                }
                let g = |i: usize| i as f32 / (m - 1) as f32;
                for i in 0..m {
                    for j in 0..m {
                        let want = rm.max_alpha(g(i.min(j)), g(i.max(j)));
                        prop_assert_eq!(lm.max(i as u8, j as u8), want, "m {} ({}, {})", m, i, j);
                        prop_assert_eq!(with_pairs.max(i as u8, j as u8), want, "m {} ({}, {}), pairs", m, i, j);
                        prop_assert_eq!(lm.max_on(g(i), g(j)), want);
                    }
                }
                for limit in [0.0f32, 0.3, 0.5, lm.max(0, (m - 1) as u8), 2.0] {
                    let r = LevelsReaching::new(&lm, limit);
                    for i in 0..m as u8 {
                        for j in 0..m as u8 {
                            prop_assert_eq!(r.reaches(i, j), lm.max(i, j) >= limit, "m {} limit {} ({}, {})", m, limit, i, j);
                        }
                    }
                }
            }
            Ok(())
        },
    );
}

#[test]
fn knot_levels_round_to_the_nearest_level() {
    let k: Vec<Knot> = (0..1000)
        .map(|i| Knot {
            t: i as f32,
            s: i as f32 / 999.0,
        })
        .collect();
    for m in [2usize, 16, 256] {
        let lv = knot_levels(&k, m).unwrap();
        for (kk, &l) in k.iter().zip(&lv) {
            assert_eq!(l as usize, ((kk.s as f64 * (m - 1) as f64).round()) as usize);
        }
    }
    assert!(knot_levels(&k, 257).is_err());
}
