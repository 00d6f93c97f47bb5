use super::*;
use crate::spline::testing::{random_ray, Rng};
use crate::tf::testing::random_table;
use crate::tf::TieRule;

/// A ray of `n` knots on 256 levels, some knots at one depth (segments of length zero).
fn level_ray(rng: &mut Rng, n: usize) -> (Vec<Knot>, Vec<u8>) {
    let mut k = random_ray(rng, n);
    for (i, x) in k.iter_mut().enumerate() {
        x.s = (x.s * 255.0).round() / 255.0;
        if i % 13 == 4 {
            x.t = (x.t * 2.0).floor() / 2.0;
        }
    }
    k.windows(2).for_each(|w| assert!(w[0].t <= w[1].t));
    let lv = k.iter().map(|x| level_of(x.s, 256) as u8).collect();
    (k, lv)
}

/// A TF clear on every other of 24 stretches.
fn comb_table(rng: &mut Rng) -> crate::tf::TfTable {
    let pts = (0..48)
        .map(|i| crate::tf::TfPoint {
            s: i as f32 / 47.0,
            rgba: [
                rng.unit() as f32,
                rng.unit() as f32,
                rng.unit() as f32,
                if (i / 2) % 2 == 0 { 0.0 } else { rng.unit() as f32 },
            ],
        })
        .collect();
    crate::tf::TransferFunction::new(pts, 1.0).unwrap().table(256).unwrap()
}

#[test]
fn pixels_in_lanes_are_each_pixel_alone_bit_for_bit() {
    // Eight lanes with AVX2, sixteen with AVX-512: each width this CPU has (none where
    // it has neither: pixels one by one are the only way there).
    for simd in Simd::available().into_iter().filter(|&s| s != Simd::Scalar) {
        lanes_match_one_by_one(simd);
    }
}

fn lanes_match_one_by_one(simd: Simd) {
    let mut rng = Rng(0x8_1a2e5);
    let (mut intervals, mut opaque, mut long) = (0, 0, 0);
    let mut scratch = LaneScratch::default();
    let width = if simd == Simd::Avx512 { 16 } else { 8 };
    for case in 0..60 {
        // Every third TF a comb of clear and opaque stretches: more clear ranges than a
        // few intervals.
        let table = if case % 3 == 0 {
            comb_table(&mut rng)
        } else {
            random_table(&mut rng, 256)
        };
        let rm = RangeMaxTable::sparse(table, TieRule::Smaller);
        // Thin and dense media: some rays turn opaque, some never do.
        let pre = PreIntegrated2d::on_levels(&rm, 256, 0.05 + rng.unit() * 40.0);
        intervals += pre.level_table().unwrap().intervals.is_some() as usize;
        for batch in 0..6 {
            // Fewer pixels than lanes, and several per lane (a lane takes the next pixel
            // where its last one ends).
            let lanes = 1 + (rng.next_u64() % (5 * width) as u64) as usize;
            // Short rays, rays of a few batches, and pixels of no segment.
            let rays: Vec<(Vec<Knot>, Vec<u8>)> = (0..lanes)
                .map(|_| {
                    let n = match rng.next_u64() % 6 {
                        0 => (rng.next_u64() % 3) as usize,
                        1 => 150 + (rng.next_u64() % 300) as usize,
                        _ => 2 + (rng.next_u64() % 60) as usize,
                    };
                    level_ray(&mut rng, n)
                })
                .collect();
            // The rays one after the other, as a view holds its pixels' knots (with their
            // levels and lengths as a view keeps them): each reads on into the next rays'
            // (up to 17 knots), as the render's pixels do.
            let all: Vec<Knot> = rays.iter().flat_map(|(k, _)| k.iter().copied()).collect();
            let counts: Vec<u32> = rays.iter().map(|(k, _)| k.len() as u32).collect();
            let offsets: Vec<u64> = counts
                .iter()
                .scan(0u64, |o, &c| Some(std::mem::replace(o, *o + c as u64)))
                .collect();
            let kl = crate::tf::levels::KnotLevels::new(&all, &counts, &offsets, 256).unwrap();
            let px: Vec<LevelPixel> = counts
                .iter()
                .zip(&offsets)
                .map(|(&c, &o)| {
                    let (a, end) = (o as usize, all.len().min((o + c as u64) as usize + 17));
                    LevelPixel {
                        levels: &kl.knots[a..end],
                        lengths: &kl.lengths[a..end],
                        n: c as usize,
                    }
                })
                .collect();
            let p = Pre::new(&pre, true, simd);
            assert_eq!(p.lanes(), width);
            let mut got = vec![[f32::NAN; 4]; lanes];
            p.render_lanes(&px, &mut scratch, &mut got);
            for (j, (k, lv)) in rays.iter().enumerate() {
                let mut alone = Pre::new(&pre, true, Simd::Scalar);
                alone.run_levels(k, lv);
                let want = alone.finish();
                opaque += (want[3] > 1.0 - OPAQUE_T as f32) as usize;
                long += (k.len() > 2 * ROUND) as usize;
                assert_eq!(
                    got[j].map(f32::to_bits),
                    want.map(f32::to_bits),
                    "{simd:?}: case {case}, batch {batch}, lane {j} of {lanes}"
                );
            }
        }
    }
    assert!(
        (5..60).contains(&intervals),
        "{intervals} TFs of clear intervals: both gathers must run"
    );
    assert!(opaque >= 20 && long >= 20, "{opaque} opaque rays, {long} long ones");
}

#[test]
fn walks_and_segment_by_segment_agree_bit_for_bit() {
    let mut rng = Rng(0xabc_def1);
    let mut walked_intervals = 0;
    for case in 0..40 {
        let rm = RangeMaxTable::sparse(random_table(&mut rng, 256), TieRule::Smaller);
        let pre = PreIntegrated2d::on_levels(&rm, 256, 0.3 + rng.unit());
        let t = pre.level_table().unwrap();
        walked_intervals += t.intervals.is_some() as usize;
        for r in 0..10 {
            let n = 20 + (rng.next_u64() % 200) as usize;
            let (k, lv) = level_ray(&mut rng, n);
            let mut by_segment = Pre::new(&pre, true, Simd::Scalar);
            for w in k.windows(2) {
                if !by_segment.segment(w[0], w[1]) {
                    break;
                }
            }
            let want = by_segment.finish().map(f32::to_bits);
            let mut p = Pre::new(&pre, true, Simd::Scalar);
            p.run_levels(&k, &lv);
            assert_eq!(p.finish().map(f32::to_bits), want, "case {case}, ray {r}");
            let mut p = Pre::new(&pre, true, Simd::Scalar);
            p.run(&k);
            assert_eq!(p.finish().map(f32::to_bits), want, "case {case}, ray {r}, run");
            // The composite is the single-precision recurrence, segment by segment.
            let (mut tr, mut c) = (1.0f32, [0.0f32; 3]);
            for (w, l) in k.windows(2).zip(lv.windows(2)) {
                let code = length_code(w[1].t - w[0].t);
                if !t.clear(l[0], l[1]) && code != 0 {
                    composite_step(&mut tr, &mut c, t.entry(l[0], l[1]), depth_of(&t, code));
                    if tr < OPAQUE_T as f32 {
                        break;
                    }
                }
            }
            assert_eq!(
                [c[0], c[1], c[2], 1.0 - tr].map(f32::to_bits),
                want,
                "case {case}, ray {r}: recurrence"
            );
        }
    }
    assert!(walked_intervals >= 5, "too few TFs whose clear ranges take the vector walk");
}

#[test]
fn long_dense_segments_are_composited_in_pieces_near_the_exact_integral() {
    // One segment twelve reference lengths long, from red to blue through a dense TF: the
    // table's entry scaled to that length gives its average colour; in pieces the front
    // (red) outweighs the back, as in the exact integral.
    let pts = (0..=8)
        .map(|i| crate::tf::TfPoint {
            s: i as f32 / 8.0,
            rgba: [1.0 - i as f32 / 8.0, 0.2, i as f32 / 8.0, 0.6],
        })
        .collect();
    let table = crate::tf::TransferFunction::new(pts, 0.5).unwrap().table(256).unwrap();
    let rm = RangeMaxTable::sparse(table, TieRule::Smaller);
    let pre = PreIntegrated2d::on_levels(&rm, 256, 1.0);
    let k = [Knot { t: 3.0, s: 25.0 / 255.0 }, Knot { t: 15.0, s: 230.0 / 255.0 }];
    let t = pre.level_table().unwrap();
    let (i, j) = (t.level(k[0].s), t.level(k[1].s));
    let e = t.entries()[pair(i, j)];
    assert!(pieces(12.0, e[3]) == 3, "{e:?}");
    let mut p = Pre::new(&pre, true, Simd::Scalar);
    assert!(p.run(&k));
    let split = p.finish();
    let (mut tr, mut c) = (1.0f32, [0.0f32; 3]);
    composite_step(&mut tr, &mut c, e, depth_of(&t, length_code(12.0)));
    let mut x = Exact::new(&rm);
    x.segment(k[0], k[1]);
    let exact = x.finish();
    let err = |a: [f32; 3]| (0..3).map(|q| (a[q] - exact[q]).abs()).fold(0.0f32, f32::max);
    let (whole, pieces3) = (err(c), err([split[0], split[1], split[2]]));
    assert!(
        whole > 0.03 && pieces3 < 0.3 * whole,
        "whole {whole}, in pieces {pieces3}: {split:?} {exact:?}"
    );
    // The interpolated levels: the step from the front level rounded half away from zero.
    assert_eq!((1..=3).map(|r| piece_level(25, 230, r, 3)).collect::<Vec<_>>(), [93, 162, 230]);
    assert_eq!((1..=4).map(|r| piece_level(200, 10, r, 4)).collect::<Vec<_>>(), [152, 105, 57, 10]);
    assert_eq!(levels_of(pair(230, 25)), (230, 25));
}
