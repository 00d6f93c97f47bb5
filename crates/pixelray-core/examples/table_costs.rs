//! Costs of the range-max tables (the seed's Table 1, measured): build time, bytes, query
//! time and incremental-update time for 1 %, 10 % and 100 % sub-range edits, for table sizes
//! 256, 4,096 and 65,536. Prints one JSON object per line:
//! `cargo run --release --example table_costs`.
use pixelray_core::tf::{RangeMaxTable, SplineRangeMax, TableKind, TfPoint, TfTable, TieRule, TransferFunction, MAX_INDEX_ENTRIES};
use std::time::Instant;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
}

fn tf(rng: &mut Rng, k: usize) -> TransferFunction {
    let pts = (0..k)
        .map(|i| TfPoint {
            s: i as f32 / (k - 1) as f32,
            rgba: [rng.unit(), rng.unit(), rng.unit(), rng.unit()],
        })
        .collect();
    TransferFunction::new(pts, 1.0).unwrap()
}

fn best_of<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..reps {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    (best, out.unwrap())
}

fn main() {
    let mut rng = Rng(0x9e3779b97f4a7c15);
    let queries: Vec<(f32, f32)> = (0..200_000)
        .map(|_| {
            let (a, b) = (rng.unit(), rng.unit());
            (a.min(b), a.max(b))
        })
        .collect();
    for n in [256usize, 4096, 65536] {
        let base = tf(&mut rng, 64).table(n).unwrap();
        let other = tf(&mut rng, 64).table(n).unwrap();
        for kind in TableKind::ALL {
            if kind.entries(n) > MAX_INDEX_ENTRIES {
                println!(
                    "{{\"kind\": \"{}\", \"n\": {n}, \"entries\": {}, \"refused\": true}}",
                    kind.name(),
                    kind.entries(n)
                );
                continue;
            }
            let reps = if n >= 65536 { 2 } else { 5 };
            let (build_s, t) = best_of(reps, || RangeMaxTable::new(base.clone(), TieRule::Smaller, kind).unwrap());
            let (q_s, sum) = best_of(3, || queries.iter().map(|&(a, b)| t.max_alpha(a, b)).sum::<f32>());
            let mut upd = Vec::new();
            for frac in [0.01, 0.10, 1.0] {
                let len = ((n as f64 * frac).round() as usize).max(1);
                let lo = (n - len) / 2;
                let hi = lo + len - 1;
                let mut edited = base.clone();
                edited.rgba[lo..=hi].copy_from_slice(&other.rgba[lo..=hi]);
                let mut best = f64::INFINITY;
                for _ in 0..reps {
                    let mut tt = RangeMaxTable::new(base.clone(), TieRule::Smaller, kind).unwrap();
                    let t0 = Instant::now();
                    tt.update(&edited, lo, hi).unwrap();
                    best = best.min(t0.elapsed().as_secs_f64());
                }
                upd.push(best);
            }
            println!(
                "{{\"kind\": \"{}\", \"n\": {n}, \"entries\": {}, \"bytes\": {}, \"build_s\": {build_s:.9}, \"query_ns\": {:.2}, \"update_1pct_s\": {:.9}, \"update_10pct_s\": {:.9}, \"update_100pct_s\": {:.9}, \"check\": {sum:.3}}}",
                kind.name(),
                kind.entries(n),
                t.bytes(),
                q_s * 1e9 / queries.len() as f64,
                upd[0],
                upd[1],
                upd[2]
            );
        }
        // T_lin: the TF's own knot list (n knots), searched with binary searches.
        let lin = tf(&mut rng, n);
        let (build_s, sp) = best_of(3, || SplineRangeMax::new(lin.clone(), TieRule::Smaller));
        let (q_s, sum) = best_of(3, || queries.iter().map(|&(a, b)| sp.query(a, b)[3]).sum::<f32>());
        let mut upd = Vec::new();
        for frac in [0.01f32, 0.10, 1.0] {
            let (lo, hi) = (0.5 - frac / 2.0, 0.5 + frac / 2.0);
            let pts: Vec<TfPoint> = lin
                .points()
                .iter()
                .map(|p| {
                    if p.s >= lo && p.s <= hi {
                        TfPoint {
                            rgba: [0.5, 0.5, 0.5, rng.unit()],
                            ..*p
                        }
                    } else {
                        *p
                    }
                })
                .collect();
            let new = TransferFunction::new(pts, 1.0).unwrap();
            let mut best = f64::INFINITY;
            for _ in 0..3 {
                let mut s2 = SplineRangeMax::new(lin.clone(), TieRule::Smaller);
                let t0 = Instant::now();
                s2.update(new.clone(), lo, hi).unwrap();
                best = best.min(t0.elapsed().as_secs_f64());
            }
            upd.push(best);
        }
        println!(
            "{{\"kind\": \"spline\", \"n\": {n}, \"entries\": {n}, \"bytes\": {}, \"build_s\": {build_s:.9}, \"query_ns\": {:.2}, \"update_1pct_s\": {:.9}, \"update_10pct_s\": {:.9}, \"update_100pct_s\": {:.9}, \"check\": {sum:.3}}}",
            sp.bytes(),
            q_s * 1e9 / queries.len() as f64,
            upd[0],
            upd[1],
            upd[2]
        );
        let _: &TfTable = &base;
    }
}
