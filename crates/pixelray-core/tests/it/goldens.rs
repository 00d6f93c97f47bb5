//! The core held to the goldens in `testdata/` directly: every case's stored view samples,
//! rendered in every mode with the case's TF and render options, must give the stored images
//! within the case's tolerance per mode (`make goldens` writes them; the shaders and the
//! Python bindings are held to the same files).

use pixelray_core::pri::{LsPri, MmPri, RlsPri};
use pixelray_core::registry::Value;
use pixelray_core::render::{Renderer, Settings, ViewSample};
use pixelray_core::spline::Knot;
use pixelray_core::tf::{TfPoint, TransferFunction};
use serde_json::Value as Json;
use std::path::{Path, PathBuf};

fn testdata() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata")
}

/// A stored array: its shape and its values as `T`.
fn npy<T: npyz::Deserialize>(path: &Path) -> (Vec<usize>, Vec<T>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let f = npyz::NpyFile::new(&bytes[..]).unwrap();
    let shape = f.shape().iter().map(|&d| d as usize).collect();
    (shape, f.into_vec().unwrap())
}

fn knots(path: &Path) -> Vec<Knot> {
    let (shape, v) = npy::<f32>(path);
    assert_eq!(shape[1], 2);
    v.chunks(2).map(|c| Knot { t: c[0], s: c[1] }).collect()
}

/// A case's render options as the registry's values.
fn options(render: &Json) -> Vec<(String, Value)> {
    let value = |v: &Json| match v {
        Json::Bool(b) => Value::Bool(*b),
        Json::Number(n) if n.is_i64() => Value::Int(n.as_i64().unwrap()),
        Json::Number(n) => Value::Float(n.as_f64().unwrap()),
        Json::String(s) => Value::Str(s.clone()),
        Json::Array(a) => Value::Floats(a.iter().map(|x| x.as_f64().unwrap()).collect()),
        _ => panic!("render option {v}"),
    };
    render.as_object().unwrap().iter().map(|(k, v)| (k.clone(), value(v))).collect()
}

#[test]
fn the_core_renders_every_golden_view_within_its_tolerance() {
    let cases = std::fs::read_dir(testdata().join("cases")).expect("testdata/cases");
    let mut checked = 0;
    for dir in cases {
        let dir = dir.unwrap().path();
        let name = dir.file_name().unwrap().to_str().unwrap().to_string();
        let case: Json = serde_json::from_str(&std::fs::read_to_string(dir.join("case.json")).unwrap()).unwrap();
        let (n, tile) = (
            case["image_px"].as_u64().unwrap() as usize,
            case["tile_px"].as_u64().unwrap() as usize,
        );
        let levels = case.get("levels").and_then(Json::as_u64).map(|l| l as usize);
        let tfj = &case["tf"];
        let points = tfj["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| {
                let p: Vec<f32> = p.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect();
                TfPoint {
                    s: p[0],
                    rgba: [p[1], p[2], p[3], p[4]],
                }
            })
            .collect();
        let tf = TransferFunction::new(points, tfj["density_scale"].as_f64().unwrap()).unwrap();
        let mut opts = options(&case["render"]);
        opts.push(("tie".into(), Value::Str(tfj["tie"].as_str().unwrap().into())));
        opts.push(("table_px".into(), Value::Int(tfj["table_size"].as_i64().unwrap())));
        opts.extend(levels.map(|l| ("levels".to_string(), Value::Int(l as i64))));
        for k in 0..case["views"].as_array().unwrap().len() {
            let f = |key: &str| dir.join(format!("view{k}_{key}.npy"));
            let (shape, mm) = npy::<f32>(&f("mm"));
            assert_eq!(shape, [n, n, 2]);
            let mm = MmPri {
                image_px: n,
                values: mm.chunks(2).map(|c| [c[0], c[1]]).collect(),
            };
            let ls = LsPri::new(n, tile, npy::<u32>(&f("ls_counts")).1, knots(&f("ls_knots"))).unwrap();
            let rls = LsPri::new(n, tile, npy::<u32>(&f("rls_counts")).1, knots(&f("rls_knots"))).unwrap();
            let rls = RlsPri::from_runs(rls, npy::<u8>(&f("rls_run_start")).1);
            let diameter = case["diameter"].as_f64().unwrap();
            let sample = ViewSample::new(mm, Some(ls), Some(rls), diameter, levels).unwrap();
            for mode in case["modes"].as_array().unwrap() {
                let mode = mode.as_str().unwrap();
                let tol = case["tolerance"][mode].as_f64().unwrap() as f32;
                let s = Settings::from_options(mode, &opts).unwrap();
                let img = Renderer::new(&tf, s).unwrap().render(&sample.view()).unwrap();
                let (shape, want) = npy::<f32>(&testdata().join(format!("render/{mode}/{name}_view{k}.npy")));
                assert_eq!(shape, [n, n, 4]);
                let worst = img
                    .as_flattened()
                    .iter()
                    .zip(&want)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0f32, f32::max);
                assert!(worst <= tol, "{name} view {k} {mode}: largest difference {worst} > {tol}");
                checked += 1;
            }
        }
    }
    assert!(checked >= 60, "only {checked} golden renders found");
}
