//! Core renders against the brute-force oracle on synthetic volumes.

use pixelray_core::geom::{ViewCamera, VolumeBox};
use pixelray_core::pri::{cast_pixel, cast_view, CastParams, RayCast, Sampling};
use pixelray_core::render::{DepthFunction, Integrator, Mode as RMode, PriView, Renderer, Settings};
use pixelray_core::spline::Simplifier;
use pixelray_core::tf::{TfPoint, TransferFunction};
use pixelray_core::volume::Volume;
use pixelray_oracle::{Camera, Depth, Mode, Oracle, TfKnot};

fn blobs(n: [usize; 3]) -> Vec<f32> {
    let centres = [[0.3, 0.4, 0.5, 0.15], [0.7, 0.6, 0.4, 0.1], [0.5, 0.5, 0.8, 0.08]];
    let mut d = Vec::with_capacity(n[0] * n[1] * n[2]);
    for z in 0..n[2] {
        for y in 0..n[1] {
            for x in 0..n[0] {
                let p = [
                    x as f64 / (n[0] - 1) as f64,
                    y as f64 / (n[1] - 1) as f64,
                    z as f64 / (n[2] - 1) as f64,
                ];
                let mut v = 0.0;
                for c in centres {
                    let r2 = (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2);
                    v += (-r2 / (c[3] * c[3])).exp();
                }
                // Exact zeros outside so the min–max grid has constant blocks to skip.
                d.push(if v < 0.02 { 0.0 } else { v.min(1.0) as f32 });
            }
        }
    }
    d
}

fn tf() -> Vec<TfPoint> {
    vec![
        TfPoint {
            s: 0.0,
            rgba: [0.0, 0.0, 0.0, 0.0],
        },
        TfPoint {
            s: 0.3,
            rgba: [0.9, 0.3, 0.1, 0.1],
        },
        TfPoint {
            s: 0.6,
            rgba: [0.2, 0.9, 0.3, 0.4],
        },
        TfPoint {
            s: 1.0,
            rgba: [1.0, 1.0, 1.0, 0.9],
        },
    ]
}

fn psnr(a: &[[f32; 4]], b: &[[f64; 4]]) -> f64 {
    let mut se = 0.0;
    for (p, q) in a.iter().zip(b) {
        for c in 0..3 {
            se += (p[c] as f64 - q[c]).powi(2);
        }
    }
    10.0 * (1.0 / (se / (3.0 * a.len() as f64))).log10()
}

fn render(
    mode: RMode,
    tf: &TransferFunction,
    v: &pixelray_core::pri::ViewPri,
    cam: &ViewCamera,
    edit: impl Fn(&mut Settings),
) -> Vec<[f32; 4]> {
    let mut s = Settings::new(mode);
    s.table_px = 4096;
    edit(&mut s);
    let r = Renderer::new(tf, s).unwrap();
    r.render(&PriView::new(&v.mm, Some(&v.ls), Some(&v.rls), cam.depth())).unwrap()
}

fn setup(dir: [f64; 3], spacing: [f64; 3]) -> (Volume, ViewCamera, Vec<f32>) {
    let dims = [24, 20, 28];
    let data = blobs(dims);
    let vol = Volume::new(data.clone(), dims, spacing).unwrap();
    let cam = ViewCamera::new(VolumeBox::new(dims, spacing).unwrap(), dir, None, 48).unwrap();
    (vol, cam, data)
}

#[test]
fn renders_match_the_oracle() {
    let pts = tf();
    let knots: Vec<TfKnot> = pts
        .iter()
        .map(|p| TfKnot {
            s: p.s as f64,
            rgba: p.rgba.map(|v| v as f64),
        })
        .collect();
    for (dir, spacing) in [([0.3, -0.5, 0.8], [1.0, 1.0, 1.0]), ([-1.0, 0.2, 0.1], [1.0, 1.5, 0.8])] {
        let (vol, cam, data) = setup(dir, spacing);
        let density = 0.6;
        let t = TransferFunction::new(pts.clone(), density).unwrap();
        let o = Oracle {
            data: &data,
            camera: Camera {
                dims: vol.dims(),
                spacing,
                direction: cam.direction,
                up: cam.up,
                image_px: cam.image_px,
            },
            tf: &knots,
            density,
            step_vox: 0.02,
        };
        for sampling in [Sampling::Uniform { step_vox: 0.5 }, Sampling::Faces] {
            let p = CastParams::new(sampling, Simplifier::BottomUp, 0.002, 16).unwrap();
            let v = cast_view(&vol, &cam, &p).unwrap();
            let exact = |s: &mut Settings| s.integrator = Integrator::Exact;
            let ea = psnr(
                &render(RMode::EmissionAbsorption, &t, &v, &cam, exact),
                &o.render(Mode::EmissionAbsorption),
            );
            assert!(ea > 40.0, "{sampling:?} {dir:?}: emission_absorption PSNR {ea:.1} dB");
            let m = render(RMode::Mip, &t, &v, &cam, |_| {});
            let mo = o.render(Mode::Mip);
            let worst = m.iter().zip(&mo).map(|(a, b)| (a[0] as f64 - b[0]).abs()).fold(0.0, f64::max);
            assert!(worst < 2.0 / 255.0, "{sampling:?} {dir:?}: MIP max error {:.2}/255", worst * 255.0);
            let mp = psnr(&render(RMode::Mop, &t, &v, &cam, |_| {}), &o.render(Mode::Mop { larger: false }));
            assert!(mp > 35.0, "{sampling:?} {dir:?}: MOP PSNR {mp:.1}");
            // Every other mode, loosely here (the real-data registry test holds the tolerances).
            let ramp = DepthFunction::Ramp { near: 1.0, far: 0.2 };
            let cases: Vec<(RMode, Mode, f64)> = vec![
                (RMode::Minip, Mode::Minip, 35.0),
                (RMode::DsmipSimple, Mode::DsmipSimple(Depth::Ramp { near: 1.0, far: 0.2 }), 30.0),
                (RMode::Dsmip, Mode::Dsmip(Depth::Ramp { near: 1.0, far: 0.2 }), 35.0),
                (
                    RMode::Lmip,
                    Mode::Lmip {
                        threshold: 0.3,
                        prominence: 0.02,
                    },
                    30.0,
                ),
                (RMode::Emission, Mode::Emission, 35.0),
                (RMode::Absorption, Mode::Absorption, 35.0),
                (RMode::Average, Mode::Average, 35.0),
                (RMode::EmissionAbsorption, Mode::EmissionAbsorption, 35.0),
            ];
            for (rm, om, min_db) in cases {
                let img = render(rm, &t, &v, &cam, |s| {
                    s.depth = ramp.clone();
                    s.lmip_threshold = 0.3;
                    s.lmip_prominence = 0.02;
                });
                let truth = o.render(om);
                let db = psnr_rgba(&img, &truth);
                assert!(db > min_db, "{sampling:?} {dir:?}: {} PSNR {db:.1} dB", rm.name());
            }
        }
    }
}

fn psnr_rgba(a: &[[f32; 4]], b: &[[f64; 4]]) -> f64 {
    let mut se = 0.0;
    for (p, q) in a.iter().zip(b) {
        for c in 0..4 {
            se += (p[c] as f64 - q[c]).powi(2);
        }
    }
    10.0 * (1.0 / (se / (4.0 * a.len() as f64)).max(1e-20)).log10()
}

#[test]
fn rls_gives_the_same_image_where_it_is_used() {
    let (vol, cam, _) = setup([0.4, -0.3, 0.85], [1.0, 1.2, 0.9]);
    let t = TransferFunction::new(tf(), 0.6).unwrap();
    let p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, 0.005, 16).unwrap();
    let v = cast_view(&vol, &cam, &p).unwrap();
    assert!(v.rls.knots.len() < v.ls.knots.len());
    let dec = [
        DepthFunction::Ramp { near: 1.0, far: 0.1 },
        DepthFunction::Exponential { density: 2.0 },
        DepthFunction::Spline(vec![(0.0, 1.0), (0.4, 0.9), (0.6, 0.3), (1.0, 0.3)]),
    ];
    for mode in [RMode::Lmip, RMode::Dsmip, RMode::DsmipSimple] {
        for d in &dec {
            for thr in [0.1f32, 0.3, 0.35] {
                // lmip reads the RLS-PRI at prominence 0 only.
                let with = render(mode, &t, &v, &cam, |s| {
                    s.depth = d.clone();
                    s.lmip_threshold = thr;
                    s.lmip_prominence = 0.0;
                });
                let without = render(mode, &t, &v, &cam, |s| {
                    s.depth = d.clone();
                    s.lmip_threshold = thr;
                    s.lmip_prominence = 0.0;
                    s.use_rls = false;
                });
                // The same image to float rounding: a segment the RLS-PRI clips at a level is
                // interpolated (and subdivided) from its clipped end.
                let off = |a: &[f32; 4], b: &[f32; 4]| (0..4).any(|c| (a[c] - b[c]).abs() > 1e-6);
                let diff: Vec<_> = with
                    .iter()
                    .zip(&without)
                    .enumerate()
                    .filter(|(_, (a, b))| off(a, b))
                    .take(3)
                    .collect();
                assert!(diff.is_empty(), "{} {d:?} {thr}: {diff:?}", mode.name());
            }
        }
    }
}

#[test]
fn empty_space_skipping_changes_nothing_it_renders() {
    let (vol, cam, _) = setup([0.2, 0.9, -0.3], [1.0; 3]);
    assert!(vol.grid().constant.iter().any(|&c| c), "the test volume must have constant blocks");
    for sampling in [Sampling::Uniform { step_vox: 0.5 }, Sampling::Faces] {
        let mut p = CastParams::new(sampling, Simplifier::Colinear, 0.0, 16).unwrap();
        let a = cast_view(&vol, &cam, &p).unwrap();
        p.skip_empty = false;
        let b = cast_view(&vol, &cam, &p).unwrap();
        assert!(a.raw_knots < b.raw_knots, "{sampling:?}: skipping saved no knots");
        assert_eq!(a.mm, b.mm);
        let t = TransferFunction::new(tf(), 0.6).unwrap();
        let exact = |s: &mut Settings| s.integrator = Integrator::Exact;
        let (ia, ib) = (
            render(RMode::EmissionAbsorption, &t, &a, &cam, exact),
            render(RMode::EmissionAbsorption, &t, &b, &cam, exact),
        );
        for (x, y) in ia.iter().zip(&ib) {
            for c in 0..4 {
                assert!((x[c] - y[c]).abs() < 1e-5, "{sampling:?}: {x:?} vs {y:?}");
            }
        }
    }
}

/// Without exact extrema the MM-PRI is the knots' range widened to the true extrema beside the
/// sampled ones (the peak and valley search): it bounds the knots and lies within the exact
/// range of the field, which `exact_mm` holds.
#[test]
fn mm_pri_bounds_the_knots_and_lies_within_the_exact_extrema() {
    let (vol, cam, _) = setup([0.5, 0.5, 0.7], [1.0; 3]);
    let mut p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::BottomUp, 0.01, 16).unwrap();
    let exact = cast_view(&vol, &cam, &p).unwrap();
    p.exact_mm = false;
    let knot_mm = cast_view(&vol, &cam, &p).unwrap();
    let mut raw = Vec::new();
    let mut widened = 0;
    for iy in 0..cam.image_px {
        for ix in 0..cam.image_px {
            cast_pixel(&vol, &cam, RayCast::samples(p.sampling).with_peaks(p.peak_tol()), ix, iy, &mut raw);
            let i = iy * cam.image_px + ix;
            let lo = raw.iter().map(|k| k.s).fold(f32::INFINITY, f32::min);
            let hi = raw.iter().map(|k| k.s).fold(f32::NEG_INFINITY, f32::max);
            let m = knot_mm.mm.values[i];
            let e = exact.mm.values[i];
            if raw.is_empty() {
                assert_eq!(m, [lo, hi], "a ray that misses has an empty range");
                continue;
            }
            assert!(m[0] <= lo && m[1] >= hi, "pixel {i}: {m:?} does not bound the knots' [{lo}, {hi}]");
            assert!(e[0] <= lo && e[1] >= hi);
            assert!(
                m[0] >= e[0] - 1e-6 && m[1] <= e[1] + 1e-6,
                "pixel {i}: {m:?} outside the field's {e:?}"
            );
            widened += (m != [lo, hi]) as usize;
        }
    }
    assert!(widened > 0, "the test must have extrema between the knots");
}

#[test]
fn cast_is_deterministic_and_tile_size_independent() {
    let (vol, cam, _) = setup([0.1, 0.2, 0.97], [1.0; 3]);
    let a = cast_view(
        &vol,
        &cam,
        &CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::BottomUp, 0.01, 16).unwrap(),
    )
    .unwrap();
    let b = cast_view(
        &vol,
        &cam,
        &CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::BottomUp, 0.01, 7).unwrap(),
    )
    .unwrap();
    assert_eq!(a.mm, b.mm);
    assert_eq!(a.ls.counts, b.ls.counts);
    let (pa, pb) = (a.ls.per_pixel(), b.ls.per_pixel());
    assert_eq!(pa, pb);
}

#[test]
fn level_tables_equal_the_direct_queries_on_quantised_scalars() {
    let (vol, cam, _) = setup([0.3, 0.7, -0.6], [1.0; 3]);
    let p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, 0.005, 16).unwrap();
    let mut v = cast_view(&vol, &cam, &p).unwrap();
    // Quantise every scalar to 8 bits, as an 8-bit store does.
    let q = |s: f32| (s.clamp(0.0, 1.0) * 255.0).round() * (1.0f32 / 255.0);
    for m in v.mm.values.iter_mut() {
        if m[0] <= m[1] {
            *m = [q(m[0]), q(m[1])];
        }
    }
    // Depths on a grid of 1/16 (as a store quantises them): every length is then a multiple
    // of 1/16 below 2¹¹/16, which a `length_code` keeps exactly.
    for k in v.ls.knots.iter_mut() {
        k.s = q(k.s);
        k.t = (k.t * 16.0).round() / 16.0;
    }
    assert!(v.ls.knots.iter().all(|k| k.t < 128.0), "depths within 2¹¹/16");
    let t = TransferFunction::new(tf(), 0.6).unwrap();
    for mode in [RMode::Mip, RMode::Mop, RMode::Minip, RMode::EmissionAbsorption] {
        for tie in [pixelray_core::tf::TieRule::Smaller, pixelray_core::tf::TieRule::Larger] {
            let fast = render(mode, &t, &v, &cam, |s| {
                s.levels = Some(256);
                s.tie = tie;
                s.preint_length = Some(1.0);
            });
            let direct = render(mode, &t, &v, &cam, |s| {
                s.tie = tie;
                s.preint_px = 256;
                s.preint_length = Some(1.0);
            });
            for (a, b) in fast.iter().zip(&direct) {
                for c in 0..4 {
                    assert!((a[c] - b[c]).abs() < 2e-5, "{} {tie:?}: {a:?} vs {b:?}", mode.name());
                }
            }
        }
    }
}
