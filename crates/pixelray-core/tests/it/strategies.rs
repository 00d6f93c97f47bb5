//! Proptest strategies and the fixed-seed runner, shared by the integration tests and the
//! unit tests (the crate includes this file as `crate::testing`): a failure is reported as the
//! smallest input that still fails, and every run draws the same cases (nothing is written to
//! disk), so that a test run is reproducible.
#![allow(dead_code)]

use pixelray_core::spline::Knot;
use pixelray_core::tf::{TfPoint, TfTable, TransferFunction};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestCaseError, TestRng, TestRunner};

/// Check `test` on `cases` inputs drawn from `strategy` with a fixed seed; a failure panics with
/// the shrunk input.
pub fn check<S: Strategy>(cases: u32, strategy: S, test: impl Fn(S::Value) -> Result<(), TestCaseError>)
where
    S::Value: std::fmt::Debug,
{
    let config = Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    };
    let mut runner = TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha));
    if let Err(e) = runner.run(&strategy, test) {
        panic!("{e}");
    }
}

/// A ray's knots: strictly increasing t, scalars in [0, 1], with runs of equal values and
/// jumps (what casts of real volumes give).
pub fn ray() -> impl Strategy<Value = Vec<Knot>> {
    prop::collection::vec((0.01f32..2.0, 0.0f32..=1.0, 0u8..4), 2..300).prop_map(|steps| {
        let mut t = 0.0f32;
        let mut last = 0.0f32;
        steps
            .into_iter()
            .map(|(dt, s, kind)| {
                t += dt;
                // 0: a new value; 1: the last one again (a plateau); 2, 3: near the last one.
                let v = match kind {
                    0 => s,
                    1 => last,
                    _ => (last + (s - 0.5) * 0.02).clamp(0.0, 1.0),
                };
                last = v;
                Knot { t, s: v }
            })
            .collect()
    })
}

/// A ray of `len` knots at t = 0, 1, … whose values lie on 2 to 7 levels (`k / levels`):
/// plateaus and equal neighbours everywhere.
pub fn level_ray(len: std::ops::Range<usize>) -> impl Strategy<Value = Vec<Knot>> {
    (2usize..8).prop_flat_map(move |levels| {
        prop::collection::vec(0..levels, len.clone()).prop_map(move |v| {
            v.into_iter()
                .enumerate()
                .map(|(i, l)| Knot {
                    t: i as f32,
                    s: l as f32 / levels as f32,
                })
                .collect()
        })
    })
}

/// A TF of 2 to 11 evenly spaced points of random colour and opacities on quarters (so that
/// ties are common).
pub fn tf() -> impl Strategy<Value = TransferFunction> {
    let point = (0.0f32..=1.0, 0.0f32..=1.0, 0.0f32..=1.0, 0u8..5);
    prop::collection::vec(point, 2..12).prop_map(|pts| {
        let k = pts.len();
        let pts = pts
            .into_iter()
            .enumerate()
            .map(|(i, (r, g, b, a))| TfPoint {
                s: i as f32 / (k - 1) as f32,
                rgba: [r, g, b, a as f32 / 4.0],
            })
            .collect();
        TransferFunction::new(pts, 1.0).unwrap()
    })
}

/// The table of a [`tf`] at `entries` entries.
pub fn table(entries: std::ops::Range<usize>) -> impl Strategy<Value = TfTable> {
    (tf(), entries).prop_map(|(tf, n)| tf.table(n).unwrap())
}

/// A scalar interval `s1 ≤ s2` in [0, 1].
pub fn interval() -> impl Strategy<Value = (f32, f32)> {
    (0.0f32..=1.0, 0.0f32..=1.0).prop_map(|(a, b)| (a.min(b), a.max(b)))
}
