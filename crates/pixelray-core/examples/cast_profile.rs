//! Times the phases of one view-sample cast on a raw uint8 volume:
//! `cargo run --release --example cast_profile -- FILE.raw X Y Z SX SY SZ [IMAGE_PX]`.
use pixelray_core::geom::{ViewCamera, VolumeBox};
use pixelray_core::pri::{cast_pixel, cast_view, CastParams, RayCast, Sampling};
use pixelray_core::spline::Simplifier;
use pixelray_core::volume::Volume;
use rayon::prelude::*;
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 8 {
        eprintln!("usage: cast_profile FILE.raw X Y Z SX SY SZ [IMAGE_PX]");
        std::process::exit(2);
    }
    let dims = [a[2].parse().unwrap(), a[3].parse().unwrap(), a[4].parse().unwrap()];
    let sp = [a[5].parse().unwrap(), a[6].parse().unwrap(), a[7].parse().unwrap()];
    let n: usize = a.get(8).map(|s| s.parse().unwrap()).unwrap_or(512);
    let bytes = std::fs::read(&a[1]).expect("read volume");
    let data: Vec<f32> = bytes.iter().map(|&b| b as f32 / 255.0).collect();
    let vol = Volume::new(data, dims, sp).unwrap();
    let cam = ViewCamera::new(VolumeBox::new(dims, sp).unwrap(), [0.5257, -0.85, 0.0], None, n).unwrap();
    let s = Sampling::Uniform { step_vox: 0.5 };
    if std::env::var_os("SIMPLIFY_ONLY").is_some() {
        // The simplifiers alone, one thread, on this view's rays.
        let rays: Vec<Vec<pixelray_core::spline::Knot>> = (0..n * n)
            .step_by(3)
            .map(|p| {
                let mut b = Vec::new();
                cast_pixel(&vol, &cam, RayCast::samples(s).with_peaks(Some(0.005)), p % n, p / n, &mut b);
                b
            })
            .collect();
        let total: usize = rays.iter().map(|r| r.len()).sum();
        for m in [Simplifier::LokovicVeach, Simplifier::Colinear, Simplifier::BottomUp] {
            let mut out = Vec::new();
            let mut best = f64::INFINITY;
            let mut kept = 0;
            for _ in 0..3 {
                let t = Instant::now();
                kept = 0;
                for r in &rays {
                    m.apply(r, 0.005, &mut out);
                    kept += out.len();
                }
                best = best.min(t.elapsed().as_secs_f64());
            }
            println!("{m:?}: {:.2} ns per raw knot ({total} → {kept})", best * 1e9 / total as f64);
        }
        return;
    }
    if std::env::var_os("CAST_ONLY").is_some() {
        // Only the full cast, a few times (for a profiler).
        let mut p = CastParams::new(s, Simplifier::LokovicVeach, 0.005, 64).unwrap();
        if std::env::var_os("CAST_BARE").is_some() {
            p.exact_mm = false;
            p.rls = false;
            p.simplifier = Simplifier::Colinear;
        }
        // CAST_EXACT=0: the MM-PRI from the knots; CAST_RLS=0: no RLS-PRI.
        let flag = |k: &str| std::env::var(k).map(|v| v != "0").unwrap_or(true);
        p.exact_mm &= flag("CAST_EXACT");
        p.rls &= flag("CAST_RLS");
        let reps: usize = std::env::var("CAST_REPS").ok().and_then(|v| v.parse().ok()).unwrap_or(5);
        for _ in 0..reps {
            let t = Instant::now();
            let v = cast_view(&vol, &cam, &p).unwrap();
            // A digest of everything the cast wrote, to compare two builds of the code.
            let mut hash = 0xcbf2_9ce4_8422_2325u64;
            let mut eat = |x: u32| hash = (hash ^ x as u64).wrapping_mul(0x100_0000_01b3);
            v.mm.values.iter().flatten().for_each(|x| eat(x.to_bits()));
            v.ls.counts.iter().for_each(|&c| eat(c));
            v.ls.knots.iter().for_each(|k| (eat(k.t.to_bits()), eat(k.s.to_bits())).1);
            v.rls.knots.iter().for_each(|k| (eat(k.t.to_bits()), eat(k.s.to_bits())).1);
            eat(v.raw_knots as u32);
            println!(
                "cast_view: {:.3} s ({} LS knots, digest {hash:016x})",
                t.elapsed().as_secs_f64(),
                v.ls.knots.len()
            );
        }
        return;
    }
    for skip in [true, false] {
        let t = Instant::now();
        let k: usize = (0..n * n)
            .into_par_iter()
            .map_init(Vec::new, |buf, p| {
                cast_pixel(&vol, &cam, RayCast::samples(s).with_skip(skip), p % n, p / n, buf);
                buf.len()
            })
            .sum();
        println!("knots only (skip {skip}): {:.3} s, {k} knots", t.elapsed().as_secs_f64());
    }
    // Same work in 8x8 micro-tiles: how much does traversal order matter?
    let order: Vec<usize> = {
        let mut o = Vec::new();
        for by in (0..n).step_by(8) {
            for bx in (0..n).step_by(8) {
                for y in by..(by + 8).min(n) {
                    for x in bx..(bx + 8).min(n) {
                        o.push(y * n + x);
                    }
                }
            }
        }
        o
    };
    let t = Instant::now();
    let k: usize = order
        .par_chunks(64)
        .map(|ch| {
            let mut buf = Vec::new();
            ch.iter()
                .map(|&p| {
                    cast_pixel(&vol, &cam, RayCast::samples(s).with_peaks(Some(0.005)), p % n, p / n, &mut buf);
                    buf.len()
                })
                .sum::<usize>()
        })
        .sum();
    println!("knots only, 8x8 order: {:.3} s, {k} knots", t.elapsed().as_secs_f64());
    // The same in cast_view's 64-pixel tiles.
    for _ in 0..2 {
        let t = Instant::now();
        let nt = n.div_ceil(64);
        let k: usize = (0..nt * nt)
            .into_par_iter()
            .map_init(Vec::new, |buf, tile| {
                let (ty, tx) = (tile / nt, tile % nt);
                let mut k = 0;
                for iy in ty * 64..((ty + 1) * 64).min(n) {
                    for ix in tx * 64..((tx + 1) * 64).min(n) {
                        cast_pixel(&vol, &cam, RayCast::samples(s), ix, iy, buf);
                        k += buf.len();
                    }
                }
                k
            })
            .sum();
        println!("knots only, 64-px tiles: {:.3} s, {k} knots", t.elapsed().as_secs_f64());
    }
    let t = Instant::now();
    let _: f32 = (0..n * n)
        .into_par_iter()
        .map(|p| pixelray_core::pri::exact_min_max(&vol, &cam, p % n, p / n, [f32::INFINITY, f32::NEG_INFINITY])[1])
        .sum();
    println!("exact min-max only: {:.3} s", t.elapsed().as_secs_f64());
    for m in [Simplifier::LokovicVeach, Simplifier::Colinear] {
        for (exact, rls) in [(false, false), (true, false), (true, true)] {
            let mut p = CastParams::new(s, m, 0.005, 64).unwrap();
            p.exact_mm = exact;
            p.rls = rls;
            // Best of 3: this machine's timings are noisy.
            let mut best = f64::INFINITY;
            let mut knots = 0;
            for _ in 0..3 {
                let t = Instant::now();
                let v = cast_view(&vol, &cam, &p).unwrap();
                best = best.min(t.elapsed().as_secs_f64());
                knots = v.ls.knots.len();
            }
            println!("cast_view {m:?} exact_mm {exact} rls {rls}: {best:.3} s (best of 3; {knots} LS knots)");
        }
    }
}
