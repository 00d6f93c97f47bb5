//! Property tests with shrinking (proptest, [`crate::strategies`]) of the core's public API.

use crate::strategies::{check, ray};
use pixelray_core::lsi::{blend_weights, nearest_samples};
use pixelray_core::quant::{decode_depths, encode_depths};
use pixelray_core::spline::{max_vertical_error, turning_points, Simplifier};
use proptest::prelude::*;

#[test]
fn every_simplifier_keeps_every_knot_within_eps_and_the_pins_in_place() {
    let eps = prop::sample::select(vec![0.0f32, 0.005, 0.01, 0.05]);
    check(128, (ray(), eps, any::<bool>()), |(ray, eps, pinned)| {
        let (mut out, mut piece, mut pins) = (Vec::new(), Vec::new(), Vec::new());
        for m in Simplifier::ALL {
            if pinned {
                turning_points(&ray, 2.0 * eps.max(0.001), &mut pins);
                m.apply_pinned(&ray, eps, &pins, &mut out, &mut piece);
            } else {
                pins.clear();
                m.apply(&ray, eps, &mut out);
            }
            let e = if m == Simplifier::Colinear { 0.0 } else { eps };
            prop_assert!(max_vertical_error(&ray, &out) <= e + 3e-6, "{:?}", m);
            prop_assert!(out.windows(2).all(|w| w[0].t < w[1].t));
            prop_assert_eq!(out.first().unwrap().t, ray[0].t);
            prop_assert_eq!(out.last().unwrap().t, ray[ray.len() - 1].t);
            for &i in &pins {
                prop_assert!(out.contains(&ray[i as usize]), "{:?}: pin {} moved", m, i);
            }
        }
        Ok(())
    });
}

#[test]
fn depth_codes_round_trip_per_pixel() {
    let lists = prop::collection::vec(prop::collection::vec(0.0f32..4000.0, 0..12), 0..40);
    let quantum = prop::sample::select(vec![0.0625f64, 0.1, 0.37]);
    check(256, (lists, quantum), |(lists, quantum)| {
        let mut t = Vec::new();
        let mut counts = Vec::new();
        for mut l in lists {
            l.sort_by(f32::total_cmp);
            counts.push(l.len() as u32);
            t.extend(l);
        }
        let d = encode_depths(&t, &counts, quantum, u32::MAX as u64).unwrap();
        let back = decode_depths(&d, &counts, quantum).unwrap();
        for (a, b) in t.iter().zip(&back) {
            prop_assert!(((*a as f64) - (*b as f64)).abs() <= quantum / 2.0 + 1e-3, "{} {}", a, b);
        }
        prop_assert_eq!(encode_depths(&back, &counts, quantum, u32::MAX as u64).unwrap(), d);
        Ok(())
    });
}

#[test]
fn a_view_between_samples_takes_the_nearest_with_weights_that_sum_to_one() {
    let v = || (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0);
    check(256, (prop::collection::vec(v(), 1..40), v(), 1usize..5), |(dirs, q, k)| {
        let unit = |(x, y, z): (f64, f64, f64)| {
            let l = (x * x + y * y + z * z).sqrt().max(1e-9);
            [x / l, y / l, z / l]
        };
        let dirs: Vec<[f64; 3]> = dirs.into_iter().map(unit).collect();
        let q = unit(q);
        let near = nearest_samples(&dirs, q, k);
        prop_assert_eq!(near.len(), k.min(dirs.len()));
        prop_assert!(near.windows(2).all(|w| w[0].1 <= w[1].1));
        // None left out is nearer than the farthest taken.
        let last = near.last().unwrap().1;
        for (i, d) in dirs.iter().enumerate() {
            let a = (d[0] * q[0] + d[1] * q[1] + d[2] * q[2]).clamp(-1.0, 1.0).acos().to_degrees();
            prop_assert!(near.iter().any(|x| x.0 == i) || a >= last - 1e-12);
        }
        let w = blend_weights(&near.iter().map(|x| x.1).collect::<Vec<_>>());
        prop_assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        prop_assert!(w.iter().all(|&x| (0.0..=1.0).contains(&x)));
        prop_assert!(
            w.windows(2).all(|p| p[0] >= p[1] - 1e-15),
            "nearer samples weigh at least as much: {:?}",
            w
        );
        Ok(())
    });
}
