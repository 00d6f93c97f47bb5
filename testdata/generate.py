"""Writes the golden cases (`make goldens`): seeded small volumes, their view samples and the
Rust reference renders. The browser shaders and the Python bindings are held to these.

Layout:
  cases/<case>/case.json          parameters, views, TF, tolerances per output
  cases/<case>/volume.npy         float32 (z, y, x) normalised volume (≤ 32³)
  cases/<case>/view<k>_mm.npy     MM-PRI (N, N, 2) float32, empty pixels NaN
  cases/<case>/view<k>_ls_counts.npy, view<k>_ls_knots.npy   LS-PRI (tile-major knots)
  cases/<case>/view<k>_rls_counts.npy, _rls_knots.npy, _rls_run_start.npy   RLS-PRI
  render/<mode>/<case>_view<k>.npy  expected premultiplied RGBA (N, N, 4) float32
  cases/<case>/ortho3_<x|y|z>_counts.npy, _knots.npy   the three orthogonal LS-PRIs
  render/offsample/<case>_*.npy     off-sample outputs (case.json "offsample"): view 0's layered
                                    slab images and MM slabs, their warps to the target camera, and
                                    ortho3 renders of the target in every mode and both slicings
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "python"))

from pixelray import _core, registry  # noqa: E402

MODES = registry.MODES
# emission_absorption: the GPU composites in float32 where the reference uses float64.
# emission, absorption, average: on 8-bit levels (case levels256) the core integrates the
# lengths of the segments' length codes (relative error at most 2⁻¹¹, docs/render-modes.md),
# the shaders the lengths themselves: up to 7e-4 on emission's unclamped sums.
TOLERANCE = {"mm": 1e-6, "ls_knots": 1e-5, "rls_knots": 1e-5, **{m: 1e-5 for m in MODES}, "emission_absorption": 5e-4, "emission": 1e-3,
             "absorption": 1e-3, "average": 1e-3}
# Render settings of every case (the shaders take the same): depth in normalised depth
# u = t / diameter, the pre-integration reference length in world units (short, so that
# long dense segments are composited in pieces, emission_absorption.rs `pieces`).
# Off-sample outputs: view 0 warped to a camera turned by TARGET_DEG; ortho3 of that camera.
OFFSAMPLE = {"source_view": 0, "target_deg": 6.0, "slabs": 4, "ortho3_step": 0.5}
OFF_TOLERANCE = {"lsi_slabs": 1e-3, "lsi_warp": 1e-3, "mm_slabs": 1e-5, "mm_slabs_warp": 1e-4, "ortho3": 2e-3}
RENDER = {"depth_kind": "ramp", "depth_params": [1.0, 0.2], "lmip_threshold": 0.3, "lmip_prominence": 0.02, "integrator": "preintegrated", "preint_px": 256,
          "preint_length": 0.25, "dsmip_tf": "knots"}


def blobs(shape, seed):
    rng = np.random.default_rng(seed)
    grids = np.meshgrid(*[np.linspace(0, 1, n) for n in shape], indexing="ij")
    v = np.zeros(shape)
    for _ in range(5):
        c = rng.uniform(0.2, 0.8, 3)
        r = rng.uniform(0.07, 0.2)
        v += rng.uniform(0.4, 1.0) * np.exp(-sum((g - ci) ** 2 for g, ci in zip(grids, c)) / r**2)
    v += 0.03 * rng.standard_normal(shape)
    v[v < 0.05] = 0
    return np.clip(v, 0, 1).astype(np.float32)


def shell(shape, seed):
    rng = np.random.default_rng(seed)
    z, y, x = np.meshgrid(*[np.linspace(-1, 1, n) for n in shape], indexing="ij")
    r = np.sqrt(x**2 + (1.3 * y) ** 2 + z**2)
    v = np.exp(-((r - 0.6) ** 2) / 0.01) + 0.5 * np.exp(-(r**2) / 0.05)
    v += 0.02 * rng.standard_normal(shape)
    return np.clip(v, 0, 1).astype(np.float32)


CASES = {
    "blobs": dict(volume=lambda: blobs((20, 24, 28), 1), spacing=(1.0, 1.0, 1.0), image_px=24, epsilon=0.005, sampling="uniform", simplifier="lokovic_veach",
                  directions=[(0.3, -0.5, 0.8), (-1.0, 0.2, 0.1)],
                  tf={"points": [[0, 0, 0, 0, 0], [0.3, 0.9, 0.3, 0.1, 0.1], [0.6, 0.2, 0.9, 0.3, 0.45], [1, 1, 1, 1, 0.9]], "density_scale": 0.5,
                      "table_size": 256, "tie": "smaller"}),
    "shell": dict(volume=lambda: shell((32, 24, 20), 2), spacing=(1.2, 1.0, 0.8), image_px=24, epsilon=0.01, sampling="faces", simplifier="bottom_up",
                  directions=[(0.0, 0.0, 1.0), (0.6, 0.6, -0.5)],
                  tf={"points": [[0, 0, 0, 0, 0], [0.5, 1, 0.5, 0, 0.5], [0.5, 0.2, 0.4, 1, 0.5], [1, 1, 1, 1, 1.0]], "density_scale": 0.8,
                      "table_size": 1024, "tie": "larger"}),
    # An 8-bit volume as an 8-bit store decodes it: every scalar on one of 256 levels, which
    # the renders' level tables and byte paths read (`ViewSample(levels=256)`).
    "levels256": dict(volume=lambda: np.round(blobs((22, 20, 26), 3) * 255).astype(np.float32) / np.float32(255), spacing=(0.9, 1.0, 1.1),
                      image_px=24, epsilon=0.005, sampling="uniform", simplifier="lokovic_veach", levels=256,
                      directions=[(0.2, 0.9, -0.3), (0.7, -0.3, 0.6)],
                      tf={"points": [[0, 0, 0, 0, 0], [0.2, 0.8, 0.2, 0.1, 0.0], [0.45, 0.9, 0.7, 0.2, 0.35], [0.7, 0.3, 0.5, 1.0, 0.6],
                                     [1, 1, 1, 1, 0.95]], "density_scale": 0.6, "table_size": 1024, "tie": "smaller"}),
}


def on_levels(a: np.ndarray, levels: int | None) -> np.ndarray:
    """Scalars on `levels` levels, as a store of that many levels decodes them (NaN kept): a
    simplified knot up to ε below 0 or above 1 gets the end level, as in `snap_to_levels`."""
    if levels is None:
        return a
    m = np.float32(levels - 1)
    return (np.clip(np.round(a.astype(np.float32) * m), 0, m) / m).astype(np.float32)


def compute(case: dict, volume: np.ndarray):
    """The Rust reference outputs of one case (used by the generator and by the tests)."""
    vol = _core.Volume(volume, case["spacing"])
    tfd = case["tf"]
    tf = _core.TransferFunction([tuple(p) for p in tfd["points"]], density_scale=tfd["density_scale"], table_size=tfd["table_size"], tie=tfd["tie"])
    views = []
    for d in case["directions"]:
        r = _core.cast_view(vol, list(d), None, image_px=case["image_px"], sampling=case["sampling"], epsilon=case["epsilon"], simplifier=case["simplifier"], tile_px=8)
        levels = case.get("levels")
        mm = r["mm"].copy()
        mm[~(mm[..., 0] <= mm[..., 1])] = np.nan
        out = {"direction": list(r["direction"]), "up": list(r["up"]), "mm": on_levels(mm, levels)}
        for key in ("ls_counts", "ls_knots", "rls_counts", "rls_knots", "rls_run_start"):
            out[key] = r[key]
        for key in ("ls_knots", "rls_knots"):
            out[key] = np.column_stack([r[key][:, 0], on_levels(r[key][:, 1], levels)])
        spline = {k: out[k] for k in ("ls_counts", "ls_knots", "rls_counts", "rls_knots", "rls_run_start")}
        sample = _core.ViewSample(out["mm"], tile_px=8, diameter=case["diameter"], levels=levels, **spline)
        for mode in MODES:
            out[mode] = sample.render(mode, tf, **case["render"])
        views.append(out)
    return views


def _target(direction):
    d = np.asarray(direction, float)
    axis = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
    axis /= np.linalg.norm(axis)
    a = np.radians(OFFSAMPLE["target_deg"])
    t = d * np.cos(a) + np.cross(axis, d) * np.sin(a) + axis * np.dot(axis, d) * (1 - np.cos(a))
    return list(t / np.linalg.norm(t))


def compute_offsample(case: dict, volume: np.ndarray, views: list) -> dict:
    """Off-sample reference outputs of one case (view 0 as the warp source)."""
    vol = _core.Volume(volume, case["spacing"])
    tfd = case["tf"]
    tf = _core.TransferFunction([tuple(p) for p in tfd["points"]], density_scale=tfd["density_scale"], table_size=tfd["table_size"], tie=tfd["tie"])
    v = views[OFFSAMPLE["source_view"]]
    sample = _core.ViewSample(v["mm"], tile_px=8, diameter=case["diameter"], ls_counts=v["ls_counts"], ls_knots=v["ls_knots"], levels=case.get("levels"))
    box = {"dims": list(vol.dims), "spacing": list(case["spacing"])}
    k = OFFSAMPLE["slabs"]
    target = _core.Volume(volume, case["spacing"]).camera(_target(v["direction"]), None, case["image_px"])
    td, tu = list(target["direction"]), list(target["up"])
    r = case["render"]
    out = {"target": {"direction": td, "up": tu}}
    out["lsi_slabs"], out["edges"] = _core.lsi_images(sample, **box, direction=v["direction"], up=v["up"], tf=tf, slabs=k, **r)
    out["mm_slabs"], _ = _core.mm_slab_values(sample, **box, direction=v["direction"], up=v["up"], slabs=k)
    src = [(sample, v["direction"], v["up"], 1.0)]
    out["lsi_warp"] = _core.warp_render(src, **box, direction=td, up=tu, image_px=case["image_px"], method="lsi", mode="emission_absorption", tf=tf, slabs=k, **r)
    for mode in registry.MM_MODES:
        out[f"mm_slabs_warp_{mode}"] = _core.warp_render(src, **box, direction=td, up=tu, image_px=case["image_px"], method="mm_slabs", mode=mode, tf=tf, slabs=k, **r)
    o3 = _core.Ortho3.build(vol, simplifier=case["simplifier"], epsilon=case["epsilon"])
    out["ortho3_axes"] = o3.axes()
    for slicing in ("axis", "view"):
        for mode in MODES:
            out[f"ortho3_{slicing}_{mode}"] = o3.render(direction=td, up=tu, image_px=case["image_px"], slicing=slicing, mode=mode, tf=tf,
                                                        step_vox=OFFSAMPLE["ortho3_step"], **r)
    return out


#: The core's registry for the browser client (names and defaults it must not list by hand).
REGISTRY_JSON = HERE.parent / "web" / "src" / "registry.json"


def registry_json() -> str:
    return json.dumps(registry.REGISTRY, indent=1, sort_keys=True) + "\n"


def write(out: Path, registry_path: Path) -> None:
    """Every golden into `out` (cases/, render/) and the registry to `registry_path`."""
    registry_path.write_text(registry_json())
    for d in ("cases", "render"):
        shutil.rmtree(out / d, ignore_errors=True)
    for name, spec in CASES.items():
        cdir = out / "cases" / name
        cdir.mkdir(parents=True)
        volume = spec["volume"]()
        np.save(cdir / "volume.npy", volume)
        case = {k: v for k, v in spec.items() if k != "volume"}
        ext = [(n - 1) * sp for n, sp in zip(volume.shape[::-1], spec["spacing"])]
        case.update({"tile_px": 8, "step_vox": 0.5, "tolerance": TOLERANCE, "modes": list(MODES), "render": RENDER,
                     "diameter": float(np.sqrt(sum(e * e for e in ext))),
                     "layout": "knots tile-major with tile_px; mm (N, N, 2) NaN = empty; renders premultiplied RGBA"})
        views = compute(case, volume)
        case["views"] = [{"direction": v["direction"], "up": v["up"]} for v in views]
        off = compute_offsample(case, volume, views)
        case["offsample"] = {**OFFSAMPLE, "target": off["target"], "edges": [float(e) for e in off["edges"]], "tolerance": OFF_TOLERANCE}
        (out / "render" / "offsample").mkdir(parents=True, exist_ok=True)
        for key, val in off.items():
            if key in ("target", "edges"):
                continue
            if key == "ortho3_axes":
                for a, (counts, knots) in enumerate(val):
                    np.save(cdir / f"ortho3_{'xyz'[a]}_counts.npy", counts)
                    np.save(cdir / f"ortho3_{'xyz'[a]}_knots.npy", knots)
                continue
            np.save(out / "render" / "offsample" / f"{name}_{key}.npy", np.asarray(val, np.float32))
        (cdir / "case.json").write_text(json.dumps(case, indent=1) + "\n")
        for k, v in enumerate(views):
            for key in ("mm", "ls_counts", "ls_knots", "rls_counts", "rls_knots", "rls_run_start"):
                np.save(cdir / f"view{k}_{key}.npy", v[key])
            for mode in MODES:
                (out / "render" / mode).mkdir(parents=True, exist_ok=True)
                np.save(out / "render" / mode / f"{name}_view{k}.npy", v[mode].astype(np.float32))
        print(f"wrote case {name}: {len(views)} views")
    (out / "render" / "offsample" / "choice.json").write_text(json.dumps(sample_choice(), indent=1) + "\n")


def sample_choice() -> dict:
    """Which samples a view between them takes, and their blend weights (`lsi::nearest_samples`,
    `lsi::blend_weights`), for directions on, between and off the level-2 samples: the client's
    mirror (web/src/ui/sphere.ts) is held to it."""
    dirs = [[float(c) for c in v] for v in _core.view_sphere("icosahedron", 2)[0]]
    unit = lambda v: [float(c) for c in np.asarray(v, np.float64) / np.linalg.norm(v)]  # noqa: E731
    rng = np.random.default_rng(11)
    queries = [dirs[5], unit(np.add(dirs[0], dirs[1])), unit(np.add(np.add(dirs[3], dirs[7]), dirs[9])), unit([0.3, -0.5, 0.8])]
    queries += [unit(rng.normal(size=3)) for _ in range(6)]
    out = []
    for q in queries:
        near = _core.nearest_samples(dirs, q, 3)
        out.append({"direction": q, "k": 3, "near": [[int(i), float(a)] for i, a in near], "weights": _core.blend_weights([a for _, a in near])})
    return {"level": 2, "dirs": dirs, "queries": out}


def check() -> int:
    """Regenerate every golden into a temporary folder and compare it with the committed ones
    (`make goldens-check`): the same files; JSON equal; integer arrays equal; float arrays
    within the case's tolerance for that output (1e-6 where it names none). Nothing is written
    here."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        write(tmp, tmp / "registry.json")
        bad = []
        if (tmp / "registry.json").read_text() != REGISTRY_JSON.read_text():
            bad.append(f"{REGISTRY_JSON}: differs from the core's registry")
        for sub in ("cases", "render"):
            old = {p.relative_to(HERE) for p in (HERE / sub).rglob("*") if p.is_file()}
            new = {p.relative_to(tmp) for p in (tmp / sub).rglob("*") if p.is_file()}
            bad += [f"{p}: not generated any more" for p in sorted(old - new)] + [f"{p}: new, not committed" for p in sorted(new - old)]
            for rel in sorted(old & new):
                a, b = HERE / rel, tmp / rel
                if rel.suffix == ".json":
                    if json.loads(a.read_text()) != json.loads(b.read_text()):
                        bad.append(f"{rel}: differs")
                    continue
                x, y = np.load(a), np.load(b)
                tol = _tolerance(rel)
                same = x.shape == y.shape and x.dtype == y.dtype and (
                    np.array_equal(x, y) if x.dtype.kind in "iub" else np.allclose(x, y, rtol=0, atol=tol, equal_nan=True))
                if not same:
                    bad.append(f"{rel}: differs (tolerance {tol})")
    for line in bad:
        print(line, file=sys.stderr)
    print(f"goldens: {'OK' if not bad else f'{len(bad)} differ'}")
    return 1 if bad else 0


def _tolerance(rel: Path) -> float:
    """The tolerance a golden file is held to: its output's (TOLERANCE by mode folder or array
    name, OFF_TOLERANCE by off-sample output), else 1e-6."""
    parts = rel.parts
    if parts[0] == "render" and parts[1] == "offsample":
        key = rel.stem.split("_", 1)[1]
        best = [k for k in OFF_TOLERANCE if key.startswith(k)]
        return float(OFF_TOLERANCE[max(best, key=len)]) if best else 1e-6
    if parts[0] == "render" and parts[1] in TOLERANCE:
        return float(TOLERANCE[parts[1]])
    for key in ("rls_knots", "ls_knots", "mm"):
        if rel.stem.endswith(key):
            return float(TOLERANCE[key])
    return 1e-6


def main(argv: list[str]) -> int:
    if argv == ["--check"]:
        return check()
    if argv:
        print("usage: generate.py [--check]", file=sys.stderr)
        return 2
    write(HERE, REGISTRY_JSON)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
