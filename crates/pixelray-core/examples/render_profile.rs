//! Times the TF-edit renders of one cast view sample on a raw uint8 volume, as a viewer
//! holding an 8-bit store's view would make them (knot scalars on 256 levels, the per-view
//! level indexes made once):
//! `cargo run --release --example render_profile -- FILE.raw X Y Z SX SY SZ TF.json [IMAGE_PX] [MODE] [REPS]`.
//! Each edit scales the TF's opacities and builds a new renderer, as the bench's TF edit does.
use pixelray_core::geom::{ViewCamera, VolumeBox};
use pixelray_core::pri::{cast_view, knot_offsets, CastParams, Sampling};
use pixelray_core::render::{level_pairs, median_segment_length, snap_to_levels, KnotLevels, Mode, PriView, Renderer, Settings};
use pixelray_core::spline::Simplifier;
use pixelray_core::tf::preint::PreIntegrated2d;
use pixelray_core::tf::{TfPoint, TransferFunction};
use pixelray_core::volume::Volume;
use std::time::Instant;

fn tf_points(json: &str) -> (Vec<TfPoint>, f64) {
    // The preset format: {"points": [[s, r, g, b, a], ...], "density_scale": d, ...}; a
    // small scan is enough for the presets this example reads.
    let json: String = json.split_whitespace().collect();
    let num = |s: &str| s.trim().parse::<f64>().expect("a number");
    let p0 = json.find("\"points\"").expect("points");
    let body = &json[p0..];
    let open = body.find('[').expect("[") + 1;
    let close = body.find("]]").expect("]]");
    let points = body[open..close + 1]
        .split(']')
        .filter_map(|c| {
            let c = c.trim_start_matches([',', '[']);
            let v: Vec<f64> = c.split(',').filter(|x| !x.trim().is_empty()).map(num).collect();
            (v.len() == 5).then(|| TfPoint {
                s: v[0] as f32,
                rgba: [v[1] as f32, v[2] as f32, v[3] as f32, v[4] as f32],
            })
        })
        .collect();
    let d0 = json.find("\"density_scale\"").expect("density_scale");
    let rest = &json[d0 + 16..];
    let end = rest.find([',', '}']).expect("end");
    (points, num(rest[..end].trim_start_matches(':')))
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 9 {
        eprintln!("usage: render_profile FILE.raw X Y Z SX SY SZ TF.json [IMAGE_PX] [MODE] [REPS]");
        std::process::exit(2);
    }
    let dims = [a[2].parse().unwrap(), a[3].parse().unwrap(), a[4].parse().unwrap()];
    let sp = [a[5].parse().unwrap(), a[6].parse().unwrap(), a[7].parse().unwrap()];
    let (points, density) = tf_points(&std::fs::read_to_string(&a[8]).expect("read TF"));
    let n: usize = a.get(9).map(|s| s.parse().unwrap()).unwrap_or(512);
    let mode = Mode::parse(a.get(10).map_or("emission_absorption", |s| s.as_str())).unwrap();
    let reps: usize = a.get(11).map(|s| s.parse().unwrap()).unwrap_or(20);
    if let Ok(v) = std::env::var("PIXELRAY_SIMD") {
        pixelray_core::lanes::limit(pixelray_core::lanes::Simd::parse(&v).expect("PIXELRAY_SIMD"));
    }
    let bytes = std::fs::read(&a[1]).expect("read volume");
    let data: Vec<f32> = bytes.iter().map(|&b| b as f32 / 255.0).collect();
    let vol = Volume::new(data, dims, sp).unwrap();
    let vbox = VolumeBox::new(dims, sp).unwrap();
    let cam = ViewCamera::new(vbox, [0.5257, -0.85, 0.0], None, n).unwrap();
    let p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, 0.005, 64).unwrap();
    let mut v = cast_view(&vol, &cam, &p).unwrap();
    let levels = 256;
    snap_to_levels(&mut v.ls.knots, levels).unwrap();
    snap_to_levels(&mut v.rls.knots, levels).unwrap();
    let off = knot_offsets(&v.ls.counts, n, 64);
    let rls_off = knot_offsets(&v.rls.counts, n, 64);
    let rls_kl = KnotLevels::new(&v.rls.knots, &v.rls.counts, &rls_off, levels).unwrap();
    let diameter = 2.0 * vbox.radius();
    let pairs = level_pairs(&v.mm, levels).unwrap();
    let kl = KnotLevels::new(&v.ls.knots, &v.ls.counts, &off, levels).unwrap();
    // The RLS-PRI too, as a store's view holds it (modes that give the same image on it read it).
    // (`NO_RLS=1`: the LS-PRI only.)
    let rls = std::env::var_os("NO_RLS").is_none().then_some(&v.rls);
    let mut view = PriView::new(&v.mm, Some(&v.ls), rls, diameter);
    view.ls_offsets = Some(&off);
    view.rls_offsets = rls.map(|_| &rls_off[..]);
    view.rls_levels = rls.map(|_| rls_kl.view());
    view.segment_length = Some(median_segment_length(&v.ls, diameter));
    view.level_pairs = Some((levels, &pairs));
    view.ls_levels = Some(kl.view());
    let mut out = vec![[0u8; 4]; n * n];
    let mut times = Vec::new();
    for k in 0..reps {
        let f = 0.8 + 0.05 * ((k + 1) % 5) as f32;
        let pts: Vec<TfPoint> = points
            .iter()
            .map(|p| TfPoint {
                s: p.s,
                rgba: [p.rgba[0], p.rgba[1], p.rgba[2], (p.rgba[3] * f).min(1.0)],
            })
            .collect();
        let t = Instant::now();
        let tf = TransferFunction::new(pts, density).unwrap();
        let mut s = Settings::new(mode);
        s.levels = Some(levels);
        s.table_px = 4096;
        let r = Renderer::with_table(&tf, tf.table(4096).unwrap(), s).unwrap();
        let built = t.elapsed().as_secs_f64();
        r.render_into_rgba8(&view, &mut out).unwrap();
        let total = t.elapsed().as_secs_f64();
        // The pre-integration table alone (emission–absorption makes it in the render), with
        // `TABLE_TIME=1`.
        let t = Instant::now();
        if std::env::var_os("TABLE_TIME").is_some() {
            std::hint::black_box(PreIntegrated2d::on_levels(r.range_max(), levels, view.segment_length.unwrap()));
        }
        times.push((total, built, t.elapsed().as_secs_f64()));
    }
    times.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (best, built, _) = times[0];
    let table = times.iter().map(|t| t.2).fold(f64::INFINITY, f64::min);
    let med = times[times.len() / 2].0;
    let lit = out.iter().filter(|p| p[3] > 0).count();
    println!(
        "{}: {n}², best {:.2} ms (renderer {:.2} ms), median {:.2} ms, {lit} pixels lit; pre-integration table alone {:.2} ms",
        mode.name(),
        best * 1e3,
        built * 1e3,
        med * 1e3,
        table * 1e3
    );
}
