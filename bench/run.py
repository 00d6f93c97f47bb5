"""pixelray benchmarks (`make bench`). Writes bench/results/*.json and bench/RESULTS.md.

Figures (bench/README.md maps each to what it measures):
  scale      brick-major builds of one volume at 128³..1024³ (16-bit Zarr): wall time per
             view, samples/s, bytes read, passes, peak RSS; one worker against two.
  e2e        `pixelray build` end to end per view on embryo, lidc_chest_ct and 1024³, with
             the build's breakdown by stage, against VTK's composite render of the same views.
  ondemand   on-demand view samples (`serve --volume`): request to sample written and
             fetched at 256³ and 1024³; the 1024³ level-1 build on 2 workers at 1.5 GiB each.
  build      per-view build time (MM + LS + RLS, one cast) and rays/s at 512² on
             lidc_chest_ct and embryo, against VTK's CPU ray caster on the same views in
             the same run (ratio = ours / VTK).
  rd         rate–distortion of the simplifiers: knots/pixel, stored bytes/view, bytes per
             knot and emission–absorption PSNR against the oracle, per method and ε;
             MM-PRI bytes per pixel.
  fidelity   MIP (MM-PRI) 99th-percentile and max error, emission–absorption PSNR at
             ε = 0.005 with the CT preset, against the fine-step float64 oracle.
  tables     range-max table costs (the seed's Table 1, measured): build, bytes, query ns,
             incremental update for 1 %, 10 %, 100 % edits, n = 256, 4,096, 65,536.
  tfedit     TF edit → new image per mode at 512² and 1024² from a built view (new TF
             tables + render on the CPU reference) against VTK re-rendering the same view
             after the same TF edit (MIP vs MIP, composite vs the other modes), on 8-bit
             (lidc_chest_ct, embryo) and 16-bit stores (headsq_ct int16, embryo ×257,
             viscous_fingers float32).
  preint     emission_absorption after a TF edit by each representation of the
             pre-integration (level-pair table on 256 levels, 2D table on the stored scalars
             at 256² and 1024², Riemann sum, exact integral): time and the error each adds
             against the exact integral, on the tfedit stores at 512².
  decode     a stored view's decode to a renderable sample at 512² and 1024² (8- and 16-bit
             stores); off-sample frames with the slabs made and kept, against VTK.
  modes      fidelity of every mode against the oracle (max, p99, PSNR) at ε = 0.005 and
             the default step, with both emission–absorption paths.
  offsample  views between the samples: LSI warp (emission_absorption PSNR) and MM-slab warp
             (MIP p99) against the angle to the nearest sample for k ∈ {4, 8, 16, 32} slabs and
             1–3 blended samples; ortho3 at random views and its stored bytes against the raw
             and zstd-compressed volume; LSI recompute time (bench/offsample.py).
  web        the browser client in headless Chromium (SwiftShader): time to first image and
             bytes fetched for a 512² lidc_chest_ct store on loopback and through a simulated
             50 Mbit/s, 40 ms link (throttled in the server); frame time of every mode next to
             the CPU reference for the same image; GPU bytes per view for each texture layout.
  serve      200 concurrent clients fetching a store's files from `pixelray serve` for 30 s
             (bench/serve_load.py): requests/s, p50/p99, errors, the server's RSS; one process
             and `--workers 2`.
  fuzz       fuzz totals per family (readers, TF and depth JSON, store files, HTTP): cases,
             clear errors, valid results, failures.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))

import pixelray  # noqa: E402
from pixelray import _core, registry  # noqa: E402
from pixelray.precompute.build import base_epsilon_for  # noqa: E402
from pixelray.store.format import Quantiser, join_depths  # noqa: E402
from pixelray.store.writer import StoreWriter  # noqa: E402
from pixelray.tf import TransferFunction  # noqa: E402
from pixelray.volume_io import load_normalised  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
RESULTS = ROOT / "bench" / "results"
DATASETS = {
    "lidc_chest_ct": ("lidc_chest_ct_256x256x133_uint8.raw", (1.40625, 1.40625, 2.5), "ct_bone"),
    "embryo": ("embryo_256x256x256_uint8.raw", (1.0, 1.0, 1.0), "ct_bone"),
}
# Every simplifier but colinear (it keeps the knots a straight line through them, not an ε bound).
METHODS = tuple(s for s in registry.SIMPLIFIERS if s != "colinear")
# Rate–distortion rows: every method as built by default (significant extrema pinned, see
# docs/cli.md), and the default method without pins, to show what they cost.
RD_RUNS = [(m, m, True) for m in METHODS] + [("lokovic_veach (no pins)", "lokovic_veach", False)]
EPSILONS = (0.0, 0.005, 0.01, 0.02, 0.05)


def load(name):
    f, spacing, tf = DATASETS[name]
    src = pixelray.open_volume(DATA / f, spacing=spacing)
    data = load_normalised(src)
    return src, data, _core.Volume(data, src.spacing), TransferFunction.load(tf)


def level0_views(vol, n, count):
    dirs, _, _ = _core.view_sphere("icosahedron", 0)
    out = []
    for v in dirs[:count]:
        cam = vol.camera([-float(c) for c in v], None, n)
        out.append(cam)
    return out


def bench_build(args, vtk_python):
    rows = []
    # Our casts: the default, MM + LS (no RLS-PRI, as the issue defines the figure), that
    # without the knots at the true peaks and the pinned extrema (`build --no-peaks`), and
    # MM + LS with the MM-PRI from the trilinear field's exact extrema along each ray
    # (`build --exact-mm`; the default takes the knots' min and max, as the issue defines it).
    variants = {"ours": {}, "mmls": {"rls": False}, "mmls_nopeaks": {"rls": False, "peaks": False, "pin_extrema": False},
                "mmls_exact": {"rls": False, "exact_mm": True}}
    peers_tf = {"vtk": None, "vtk_grey": TransferFunction.load("grey_ramp"),
                # Thin enough that no ray reaches VTK's early-termination opacity: the whole ray is integrated.
                "vtk_thin": TransferFunction.from_dict({"points": [[0, 0, 0, 0, 0], [1, 1, 1, 1, 1]], "density_scale": 0.002}, "thin ramp")}
    for name in DATASETS:
        src, data, vol, tf = load(name)
        n = 512
        step = 0.5
        for vi, cam in enumerate(level0_views(vol, n, args.views)):
            cast = lambda **kw: _core.cast_view(vol, list(cam["direction"]), list(cam["up"]), image_px=n, step_vox=step, epsilon=0.005,  # noqa: E731
                                                tile_px=64, **kw)
            times = {k: [] for k in variants}
            peer = {k: [] for k in peers_tf} if vtk_python else {}
            info = {}
            # Rounds of all our casts then all of VTK's renders, each side's best over all
            # rounds: this machine's speed drifts by up to half within minutes, and both sides
            # then sample the same drift.
            for _ in range(args.repeats):
                for key, kw in variants.items():
                    t0 = time.perf_counter()
                    r = cast(**kw)
                    times[key].append(time.perf_counter() - t0)
                    if key == "ours":
                        ref = r
                for key in peer:
                    peer_tf = peers_tf[key] or tf
                    req = {"volume": str(DATA / DATASETS[name][0]), "dims": [src.shape[2], src.shape[1], src.shape[0]], "dtype": "u1",
                           "spacing": list(src.spacing), "value_range": list(src.value_range), "tf_points": [list(p) for p in peer_tf.points],
                           "density_scale": peer_tf.density_scale, "image_px": n, "step_world": step * min(src.spacing),
                           "center": list(cam["center"]), "radius": cam["radius"], "direction": list(cam["direction"]), "up": list(cam["up"]),
                           "repeats": 2, "mode": "composite"}
                    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
                        json.dump(req, f)
                    env = dict(os.environ, VTK_DEFAULT_OPENGL_WINDOW="vtkEGLRenderWindow")
                    out = subprocess.run([vtk_python, str(ROOT / "bench" / "vtk_peer.py"), f.name], capture_output=True, text=True, env=env, check=True)
                    os.unlink(f.name)
                    v = json.loads(out.stdout.strip().splitlines()[-1])
                    peer[key] += v["render_s"]
                    info = {"vtk_version": v["vtk_version"], "vtk_threads": v["threads"]}
            r = ref
            # Store encode + write of the same view (not part of the VTK comparison).
            with tempfile.TemporaryDirectory() as d:
                w = _writer(d, src, n, step)
                t0 = time.perf_counter()
                w.write_view(0, r)
                write_s = time.perf_counter() - t0
            row = {"dataset": name, "view": vi, "image_px": n, "step_vox": step, "repeats": args.repeats, "ours_s": min(times["ours"]),
                   "ours_all_s": times["ours"], "write_s": write_s, "rays": n * n, "rays_hit": int(r["rays_hit"]), "raw_knots": int(r["raw_knots"]),
                   "ls_knots": int(r["ls_counts"].sum()), **info}
            row["ours_rays_per_s"] = n * n / row["ours_s"]
            for key in ("mmls", "mmls_nopeaks", "mmls_exact"):
                row[f"{key}_s"] = min(times[key])
                row[f"{key}_all_s"] = times[key]
            for key, ts in peer.items():
                row.update({f"{key}_s": min(ts), f"{key}_all_s": ts})
                row[f"{key}_ratio"] = row["ours_s"] / row[f"{key}_s"]
                row[f"{key}_mmls_ratio"] = row["mmls_s"] / row[f"{key}_s"]
                row[f"{key}_nopeaks_ratio"] = row["mmls_nopeaks_s"] / row[f"{key}_s"]
                row[f"{key}_exact_ratio"] = row["mmls_exact_s"] / row[f"{key}_s"]
            rows.append(row)
            print(f"build {name} view {vi}: ours {row['ours_s']:.3f} s ({row['ours_rays_per_s'] / 1e6:.2f} Mrays/s), MM + LS {row['mmls_s']:.3f} s, "
                  f"exact MM {row['mmls_exact_s']:.3f} s, write {write_s:.3f} s"
                  + (f", VTK {row['vtk_s']:.3f} s (ct_bone; MM + LS ratio {row['vtk_mmls_ratio']:.2f}), {row['vtk_grey_s']:.3f} s (grey ramp), "
                     f"{row['vtk_thin_s']:.3f} s (thin ramp; MM + LS ratio {row['vtk_thin_mmls_ratio']:.2f}, exact MM {row['vtk_thin_exact_ratio']:.2f})"
                     if vtk_python else ""), flush=True)
    return rows


def _writer(d, src, n, step, scalar_bits=8, epsilon=registry.BUILD["epsilon"], peaks=True):
    """A store writer of the format pixelray builds, for views cast at `epsilon` (their base layer
    at the default base ε)."""
    meta = {"volume": {"dims": [1, 1, 1]}, "build": {"tile_px": 64, "image_px": n, "base_epsilon": base_epsilon_for(epsilon), "peaks": peaks},
            "quantisation": Quantiser(scalar_bits, step * min(src.spacing) / 8, "<u2").to_attrs(), "views": []}
    return StoreWriter(Path(d) / "s.pri", meta=meta)


def psnr(a, b):
    mse = float(np.mean((a[..., :3] - b[..., :3]) ** 2))
    return 10 * np.log10(1.0 / max(mse, 1e-20))


def bench_rd(args):
    rows = []
    mm_rows = []
    for name in DATASETS:
        src, data, vol, tf = load(name)
        n = args.rd_px
        cams = level0_views(vol, n, args.rd_views)
        refs = [_core.oracle_render(data, src.spacing, list(c["direction"]), list(c["up"]), image_px=n, mode="emission_absorption",
                                    tf_points=list(tf.points), density_scale=tf.density_scale, step_vox=0.05) for c in cams]
        for label, method, pins in RD_RUNS:
            for eps in EPSILONS:
                knots = bytes_ls = bytes_all = hit = 0
                ps = []
                t_cast = 0.0
                for cam, ref in zip(cams, refs):
                    t0 = time.perf_counter()
                    r = _core.cast_view(vol, list(cam["direction"]), list(cam["up"]), image_px=n, epsilon=eps, simplifier=method, tile_px=64,
                                        pin_extrema=pins)
                    t_cast += time.perf_counter() - t0
                    with tempfile.TemporaryDirectory() as d:
                        w = _writer(d, src, n, 0.5, epsilon=eps, peaks=pins)
                        sizes = w.write_view(0, r)
                        st_view = _decode(Path(d) / "s.pri" / "views" / "000000", w, n)
                    img = _core.ViewSample(r["mm"], ls_counts=st_view[0], ls_knots=st_view[1], tile_px=64, diameter=2 * cam["radius"]).render(
                        "emission_absorption", tf.core, integrator="exact")
                    ps.append(psnr(img, ref))
                    k = int(r["ls_counts"].sum())
                    knots += k
                    hit += int(r["rays_hit"])
                    bytes_ls += sum(b for a, b in sizes.items() if a != "mm")  # both layers
                    bytes_all += sum(sizes.values())
                    if method == METHODS[0] and eps == EPSILONS[0]:
                        mm_rows.append({"dataset": name, "image_px": n, "mm_bytes": sizes["mm"], "mm_bytes_per_pixel": sizes["mm"] / (n * n)})
                row = {"dataset": name, "method": label, "epsilon": eps, "image_px": n, "views": len(cams),
                       "knots_per_pixel": knots / max(1, hit), "ls_bytes_per_view": bytes_ls / len(cams), "stored_bytes_per_view": bytes_all / len(cams),
                       "ls_bytes_per_knot": bytes_ls / max(1, knots), "ea_psnr_db": float(np.mean(ps)), "ea_psnr_min_db": float(np.min(ps)),
                       "cast_s_per_view": t_cast / len(cams)}
                rows.append(row)
                print(f"rd {name} {label} eps {eps}: {row['knots_per_pixel']:.1f} knots/px, {row['ls_bytes_per_knot']:.2f} B/knot, "
                      f"{row['stored_bytes_per_view'] / 1e3:.0f} kB/view, PSNR {row['ea_psnr_db']:.1f} dB", flush=True)
    return rows, mm_rows


def _decode(view_dir, writer, n):
    """The LS-PRI `writer` stored in `view_dir`: its two layers' codes decoded and merged."""
    import zarr

    g = zarr.open_group(str(view_dir), mode="r")
    order = _core.tile_order(n, 64)
    q = writer.quant

    def layer(p):
        counts = g[f"{p}_counts"][...].astype(np.uint32)
        t = join_depths(g[f"{p}_t"][...], g[f"{p}_t_wide"][...], q.t_dtype)
        return counts, q.decode_knots(t, g[f"{p}_s"][...], counts.ravel()[order])
    (c, k), (rc, rk) = layer("ls"), layer("ls_refine")
    return c + rc, _core.merge_layers(k, c.ravel()[order], rk, rc.ravel()[order])


def bench_fidelity(args):
    rows = []
    for name in DATASETS:
        src, data, vol, tf = load(name)
        grey = TransferFunction.load("grey_ramp")
        n = args.fid_px
        for vi, cam in enumerate(level0_views(vol, n, args.rd_views)):
            q = Quantiser(8, 1.0, "<u4")
            # The default MM-PRI (the knots' min and max, the issue's definition), and the
            # field's exact extrema along each ray (`build --exact-mm`).
            mms = {"": None, "exact_": None}
            for key in mms:
                r = _core.cast_view(vol, list(cam["direction"]), list(cam["up"]), image_px=n, epsilon=0.005, tile_px=64, exact_mm=key == "exact_")
                mms[key] = q.decode_mm(q.encode_mm(r["mm"]))
            row = {"dataset": name, "view": vi, "image_px": n}
            for tname, t in (("grey_ramp", grey), ("ct_bone", tf)):
                ref = _core.oracle_render(data, src.spacing, list(cam["direction"]), list(cam["up"]), image_px=n, mode="mip",
                                          tf_points=list(t.points), density_scale=t.density_scale, step_vox=0.02)
                for key, mm in mms.items():
                    img = _core.ViewSample(mm).render("mip", t.core)
                    err = np.abs(img[..., 0] - ref[..., 0])
                    row[f"{key}mip_{tname}_p99_255"] = float(np.percentile(err, 99) * 255)
                    row[f"{key}mip_{tname}_max_255"] = float(err.max() * 255)
            rows.append(row)
            print(f"fidelity {name} view {vi}: MIP p99 {row['mip_grey_ramp_p99_255']:.2f}/255 max {row['mip_grey_ramp_max_255']:.2f}/255 (grey ramp); "
                  f"{row['mip_ct_bone_p99_255']:.2f}/255 max {row['mip_ct_bone_max_255']:.2f}/255 (ct_bone)", flush=True)
    return rows


def bench_tables(args):
    out = subprocess.run(["cargo", "run", "--release", "-q", "--example", "table_costs", "-p", "pixelray-core"], cwd=ROOT,
                         capture_output=True, text=True, check=True)
    rows = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    for r in rows:
        if r.get("refused"):
            print(f"tables {r['kind']} n={r['n']}: refused ({r['entries']:,} entries)", flush=True)
        else:
            print(f"tables {r['kind']} n={r['n']}: build {r['build_s'] * 1e3:.3f} ms, {r['bytes']:,} B, query {r['query_ns']:.1f} ns, "
                  f"update 1%/10%/100% {r['update_1pct_s'] * 1e6:.1f}/{r['update_10pct_s'] * 1e6:.1f}/{r['update_100pct_s'] * 1e6:.1f} µs", flush=True)
    return rows


def _modes():
    return list(registry.MODES)


def _edited(tf: TransferFunction, k: int) -> TransferFunction:
    """The k-th edit of a TF: its opacities scaled (a new table every time)."""
    f = 0.8 + 0.05 * (k % 5)
    pts = [[p[0], p[1], p[2], p[3], min(1.0, p[4] * f)] for p in tf.points]
    return TransferFunction.from_dict({"points": pts, "density_scale": tf.density_scale, "table_size": tf.table_size, "tie": tf.tie}, "edit")


#: The stores a TF edit is measured on: name, raw file, spacing, TF, scale (embryo ×257: the
#: same volume on 65,536 levels), the VTK peer's dtype. 8-bit data gives 8-bit stores, the rest
#: (int16 CT, ×257 embryo, float32 simulation) 16-bit stores.
TFEDIT = [
    ("lidc_chest_ct", "lidc_chest_ct_256x256x133_uint8.raw", (1.40625, 1.40625, 2.5), "ct_bone", 1),
    ("embryo", "embryo_256x256x256_uint8.raw", (1.0, 1.0, 1.0), "ct_bone", 1),
    ("headsq_ct (int16)", "headsq_ct_64x64x93_int16.raw", (3.2, 3.2, 1.5), "ct_bone", 1),
    ("embryo ×257 (u16)", "embryo_256x256x256_uint8.raw", (1.0, 1.0, 1.0), "ct_bone", 257),
    ("viscous_fingers (float32)", "viscous_fingers_density_t60_64x64x64_float32.raw", (1.0, 1.0, 1.0), "hot", 1),
]


def _tfedit_volume(d: Path, entry):
    """The volume of a TFEDIT entry (its source, normalised data, core volume, TF) and the
    raw file and dtype the VTK peer reads (embryo ×257 written to `d` as 16-bit)."""
    name, f, spacing, tfn, scale = entry
    raw = DATA / f
    if scale != 1:
        wide = np.fromfile(raw, "<u1").astype("<u2") * np.uint16(scale)
        raw = d / "embryo_x257_256x256x256_uint16.raw"
        wide.tofile(raw)
    src = pixelray.open_volume(raw, spacing=spacing)
    data = load_normalised(src)
    dtype = np.dtype(src.dtype).newbyteorder("<").str.lstrip("<|")
    return src, data, _core.Volume(data, src.spacing), TransferFunction.load(tfn), raw, dtype


def _vtk_edits(vtk_python, raw, dtype, src, tf, cam, n, vmode, repeats):
    """VTK's best re-render of the view after each of `repeats` TF edits."""
    edits = [[list(p) for p in _edited(tf, k).points] for k in range(repeats + 1)]
    req = {"volume": str(raw), "dims": [src.shape[2], src.shape[1], src.shape[0]], "dtype": dtype,
           "spacing": list(src.spacing), "value_range": list(src.value_range), "tf_points": [list(p) for p in tf.points],
           "density_scale": tf.density_scale, "image_px": n, "step_world": 0.5 * min(src.spacing), "center": list(cam["center"]),
           "radius": cam["radius"], "direction": list(cam["direction"]), "up": list(cam["up"]), "repeats": 1, "mode": vmode,
           "edit_tfs": edits}
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(req, f)
    env = dict(os.environ, VTK_DEFAULT_OPENGL_WINDOW="vtkEGLRenderWindow")
    out = subprocess.run([vtk_python, str(ROOT / "bench" / "vtk_peer.py"), f.name], capture_output=True, text=True, env=env, check=True)
    os.unlink(f.name)
    return min(json.loads(out.stdout.strip().splitlines()[-1])["edit_render_s"])


def _default_epsilon(data, src, bits):
    """The ε a default build of `data` chooses (precompute/quality.py, on its central crop)."""
    from pixelray.precompute import quality

    crop = tuple(slice(lo, hi) for lo, hi in quality.central_crop(data.shape))
    cast = {"sampling": "uniform", "step_vox": 0.5, "simplifier": registry.BUILD["simplifier"], "tile_px": 64, "peaks": True, "pin_extrema": True}
    q = Quantiser(bits, 0.5 * min(src.spacing) / 8, "<u4")
    return quality.calibrate(np.ascontiguousarray(data[crop]), src.spacing, quality_db=registry.DEFAULT_QUALITY_DB, cast=cast, quant=q).epsilon


def bench_tfedit(args, vtk_python):
    """A TF edit → a new image of one view per mode, on 8-bit and 16-bit stores (the view
    quantised as the store holds it), against VTK re-rendering the view after the same edit."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for entry in TFEDIT:
            name = entry[0]
            src, data, vol, tf, raw, vtk_dtype = _tfedit_volume(Path(tmp), entry)
            bits = 8 if np.dtype(src.dtype) == np.uint8 and entry[4] == 1 else 16
            # ε as the default build chooses it (its quality target, every preset).
            eps = _default_epsilon(data, src, bits)
            for n in (512, 1024):
                cam = level0_views(vol, n, 1)[0]
                r = _core.cast_view(vol, list(cam["direction"]), list(cam["up"]), image_px=n, epsilon=eps, tile_px=64)
                # The view as a store holds it, decoded into the core once (a TF edit does not
                # touch the PRI).
                q = Quantiser(bits, 0.5 * min(src.spacing) / 8, "<u4")
                mm = q.decode_mm(q.encode_mm(r["mm"]))
                quant = lambda k: np.stack([k[:, 0], q.decode_s(q.encode_s(k[:, 1]))], 1) if k.size else k  # noqa: E731
                # As a format-2 store holds it: the RLS-PRI derived by the renders that read it.
                sample = _core.ViewSample(mm, ls_counts=r["ls_counts"], ls_knots=quant(r["ls_knots"]), tile_px=64,
                                          diameter=2 * cam["radius"], levels=1 << bits)
                knots = int(len(r["ls_knots"]))
                del r
                # Rounds of VTK's edits then ours, each side's best over all rounds: this
                # machine's speed drifts by half over minutes, and both sides then sample it.
                peer: dict = {}
                best: dict = {}
                for _ in range(args.tfedit_rounds):
                    if vtk_python:
                        for vmode in ("mip", "composite"):
                            t = _vtk_edits(vtk_python, raw, vtk_dtype, src, tf, cam, n, vmode, args.tfedit_repeats)
                            peer[vmode] = min(peer.get(vmode, t), t)
                    # The image a viewer re-renders into (VTK too renders into its existing
                    # window): 8-bit RGBA as it is displayed (VTK's window is 8-bit too), and
                    # float32 for comparison.
                    images = {"u8": np.zeros((n, n, 4), np.uint8), "f32": np.zeros((n, n, 4), np.float32)}
                    for mode in _modes():
                        for kind, image in images.items():
                            times = []
                            # An MM-mode edit takes under a millisecond, where the threads'
                            # wake-up alone varies by half of that: more repeats.
                            reps = args.tfedit_repeats * (5 if mode in registry.MM_MODES else 1)
                            for k in range(reps):
                                t0 = time.perf_counter()
                                e = _edited(tf, k + 1)  # compiles the new TF (table + range-max table)
                                sample.render(mode, e.core, out=image)
                                times.append(time.perf_counter() - t0)
                            best.setdefault((mode, kind), []).extend(times)
                del sample
                for mode in _modes():
                    u8, f32 = best[(mode, "u8")], best[(mode, "f32")]
                    row = {"dataset": name, "scalar_bits": bits, "epsilon": eps, "knots": knots, "image_px": n, "mode": mode, "ours_s": min(u8),
                           "ours_all_s": u8, "ours_f32_s": min(f32), "rounds": args.tfedit_rounds}
                    vmode = "mip" if mode in registry.MM_MODES else "composite"
                    if vmode in peer:
                        row.update({"vtk_mode": vmode, "vtk_s": peer[vmode], "speedup": peer[vmode] / row["ours_s"],
                                    "speedup_f32": peer[vmode] / row["ours_f32_s"]})
                    rows.append(row)
                    print(f"tfedit {name} {n}² {mode}: ours {row['ours_s'] * 1e3:.2f} ms (float32 {row['ours_f32_s'] * 1e3:.2f} ms)"
                          + (f", VTK {vmode} {row['vtk_s'] * 1e3:.0f} ms, {row['speedup']:.1f}× faster" if vmode in peer else ""), flush=True)
    return rows


#: The representations of emission–absorption measured by `bench_preint`: (name, render options).
PREINT = [
    ("level-pair table, 256 levels (default)", {}),
    ("2D table on the stored scalars, 256²", {"exact_scalars": True, "preint_px": 256}),
    ("2D table on the stored scalars, 1024²", {"exact_scalars": True, "preint_px": 1024}),
    ("Riemann sum on the stored scalars", {"exact_scalars": True, "integrator": "riemann"}),
    ("exact integral on the stored scalars (reference)", {"exact_scalars": True, "integrator": "exact"}),
]


def bench_preint(args):
    """emission_absorption after a TF edit by each representation of the pre-integration
    (`PREINT`), on the tfedit stores as they hold their views (8-bit, 16-bit, float): the time
    of a TF edit and the error each adds against the exact integral of the stored splines."""
    rows = []
    n = 512
    with tempfile.TemporaryDirectory() as tmp:
        for entry in TFEDIT:
            name = entry[0]
            src, data, vol, tf, raw, vtk_dtype = _tfedit_volume(Path(tmp), entry)
            bits = 8 if np.dtype(src.dtype) == np.uint8 and entry[4] == 1 else 16
            cam = level0_views(vol, n, 1)[0]
            r = _core.cast_view(vol, list(cam["direction"]), list(cam["up"]), image_px=n, epsilon=0.005, tile_px=64)
            q = Quantiser(bits, 0.5 * min(src.spacing) / 8, "<u4")
            quant = lambda k: np.stack([k[:, 0], q.decode_s(q.encode_s(k[:, 1]))], 1) if k.size else k  # noqa: E731
            sample = _core.ViewSample(q.decode_mm(q.encode_mm(r["mm"])), ls_counts=r["ls_counts"], ls_knots=quant(r["ls_knots"]),
                                      rls_counts=r["rls_counts"], rls_knots=quant(r["rls_knots"]), rls_run_start=r["rls_run_start"],
                                      tile_px=64, diameter=2 * cam["radius"], levels=1 << bits)
            del r
            images, times = {}, {}
            for _ in range(args.repeats):
                for label, opts in PREINT:
                    t0 = time.perf_counter()
                    e = _edited(tf, 1)
                    img = sample.render("emission_absorption", e.core, **opts)
                    times[label] = min(times.get(label, float("inf")), time.perf_counter() - t0)
                    images[label] = img
            ref = images[PREINT[-1][0]]
            for label, _ in PREINT:
                d = np.abs(images[label].astype(np.float64) - ref) * 255
                rows.append({"dataset": name, "scalar_bits": bits, "image_px": n, "representation": label, "edit_s": times[label],
                             "max_255": float(d.max()), "p99_255": float(np.percentile(d, 99))})
                print(f"preint {name} {n}² {label}: {times[label] * 1e3:.1f} ms, max {d.max():.2f}/255", flush=True)
    return rows


def bench_preint_fidelity(args):
    """The pre-integration against the exact integral of the same splines, both against the
    oracle: every volume in ../shared/data, built with the defaults (the quality target) at
    level 0 and `--preint-fid-px`, five views, every preset; the worst pixel of each."""
    from pixelray.tf import PRESETS

    rows = []
    n = args.preint_fid_px
    tfs = {k: TransferFunction.load(k) for k in PRESETS}
    info = json.loads((DATA / "info.json").read_text())
    for f in sorted(p.name for p in DATA.glob("*.raw")):
        src = pixelray.open_volume(DATA / f, spacing=tuple(info[f]["spacing"]))
        data = load_normalised(src)
        with tempfile.TemporaryDirectory() as d:
            st = pixelray.open_store(pixelray.build(src, out=Path(d) / "s.pri", level=0, image_px=n, progress=False))
            for k, tf in tfs.items():
                worst = {"preintegrated": 0.0, "exact": 0.0}
                for vid in (0, 1, 4, 5, 8):
                    v = st.view(vid)
                    ref = _core.oracle_render(data, src.spacing, list(v.direction), list(v.up), image_px=n, mode="emission_absorption",
                                              tf_points=list(tf.points), density_scale=tf.density_scale, tie=tf.tie, step_vox=0.05)
                    for integ in worst:
                        img = v.sample().render("emission_absorption", tf.core, integrator=integ)
                        worst[integ] = max(worst[integ], float(np.abs(img.astype(np.float64) - ref).max() * 255))
                rows.append({"file": f, "image_px": n, "epsilon": st.build_params["epsilon"], "tf": k, "preint_max_255": worst["preintegrated"],
                             "exact_max_255": worst["exact"], "ratio": worst["preintegrated"] / max(worst["exact"], 1e-9)})
                print(f"preint_fidelity {f} {k}: {worst['preintegrated']:.2f} / {worst['exact']:.2f} /255 = {rows[-1]['ratio']:.2f}", flush=True)
    return rows


def _dir_bytes(d: Path) -> int:
    return sum(f.stat().st_size for f in d.rglob("*") if f.is_file())


def bench_decode(args, vtk_python):
    """A new view's first image: the decode of a stored view (bytes on disk → a renderable
    `ViewSample`, `View.sample()` on a freshly opened store) at 512² and 1024², on 8-bit and
    16-bit stores; then off-sample frames of lidc_chest_ct at 512² rotated from a sample,
    with the sample's slabs made anew and kept (`_core.Slabs`), against VTK rendering the same
    camera from the volume."""

    out = {"decode": [], "frames": []}
    with tempfile.TemporaryDirectory() as tmp:
        for entry in (TFEDIT[1], TFEDIT[3]):
            name = entry[0]
            src = _tfedit_volume(Path(tmp), entry)[0]
            for n in (512, 1024):
                store = Path(tmp) / f"{n}.pri"
                pixelray.build(src, out=store, level=0, image_px=n, epsilon=0.005, progress=False, overwrite=True)
                pixelray.open_store(store).view(1).sample()  # warm-up: the heap grows once per process
                for vid in range(0, 12, 4):
                    times = []
                    for _ in range(args.repeats):
                        st = pixelray.open_store(store)  # nothing kept from the last round
                        v = st.view(vid)
                        t0 = time.perf_counter()
                        v.sample()
                        times.append(time.perf_counter() - t0)
                    vb = _dir_bytes(store / "views" / f"{vid:06d}")
                    knots = int(st.view(vid).ls()[1].shape[0])
                    out["decode"].append({"dataset": name, "scalar_bits": st.quant.scalar_bits, "image_px": n, "view": vid, "bytes": vb,
                                          "knots": knots, "decode_s": min(times), "decode_median_s": float(np.median(times))})
                    print(f"decode {name} {n}² view {vid}: {min(times) * 1e3:.0f} ms for {vb / 1e6:.1f} MB, {knots / 1e6:.2f} M knots", flush=True)
    # Off-sample frames through `render_view`: a lidc_chest_ct store (level 0, 512²), view 3
    # turned by 3–6°: the first frame decodes the sample and makes its slabs, the next ones
    # (other angles, the same TF) warp the kept slabs.
    from pixelray.offsample import render_view

    name = "lidc_chest_ct"
    f, spacing, tfname = DATASETS[name]
    src, _, vol, tf = load(name)
    n = 512
    with tempfile.TemporaryDirectory() as tmp:
        store = pixelray.open_store(pixelray.build(src, out=Path(tmp) / "s.pri", level=0, image_px=n, epsilon=0.005, progress=False))
        v = store.view(3)
        d0 = np.asarray(v.direction)
        axis = np.cross(d0, [0.0, 0.0, 1.0])
        axis /= np.linalg.norm(axis)

        def turned(deg):
            a = np.radians(deg)
            return [float(x) for x in d0 * np.cos(a) + np.cross(axis, d0) * np.sin(a)]

        for method, mode, vmode in (("lsi", "emission_absorption", "composite"), ("mm_slabs", "mip", "mip")):
            firsts, kept = [], []
            for _ in range(args.repeats):
                st = pixelray.open_store(store.path)  # nothing decoded or kept
                t0 = time.perf_counter()
                render_view(st, direction=turned(3.0), method=method, mode=mode, tf=tf)
                firsts.append(time.perf_counter() - t0)
                for deg in (4.0, 5.0, 6.0):
                    t0 = time.perf_counter()
                    render_view(st, direction=turned(deg), method=method, mode=mode, tf=tf)
                    kept.append(time.perf_counter() - t0)
            slabs = next(iter(st._kept_slabs.values()))[1]
            row = {"dataset": name, "image_px": n, "method": method, "mode": mode, "slabs": 32, "first_frame_s": min(firsts),
                   "kept_slabs_s": min(kept), "kept_median_s": float(np.median(kept)), "slab_bytes": slabs.nbytes}
            if vtk_python:
                cam = vol.camera(turned(5.0), None, n)
                row["vtk_s"] = _vtk_edits(vtk_python, DATA / f, "u1", src, tf, cam, n, vmode, args.repeats)
                row["vtk_mode"] = vmode
            out["frames"].append(row)
            print(f"frame {method} {mode} 512²: first {row['first_frame_s'] * 1e3:.0f} ms, kept slabs {row['kept_slabs_s'] * 1e3:.0f} ms"
                  + (f", VTK {vmode} {row['vtk_s'] * 1e3:.0f} ms" if "vtk_s" in row else ""), flush=True)
    return out


def _errors(img, truth):
    hit = (img[..., 3] > 0) | (truth[..., 3] > 0)
    e = np.abs(img[hit].astype(np.float64) - truth[hit])
    mse = float(np.mean((img.astype(np.float64) - truth) ** 2))
    return float(np.percentile(e, 99) * 255), float(e.max() * 255), float(10 * np.log10(1 / max(mse, 1e-20)))


def bench_modes(args):
    rows = []
    for name in DATASETS:
        src, data, vol, tf = load(name)
        n = args.modes_px
        cam = level0_views(vol, n, 1)[0]
        r = _core.cast_view(vol, list(cam["direction"]), list(cam["up"]), image_px=n, epsilon=0.005, tile_px=64)
        sample = _core.ViewSample(r["mm"], tile_px=64, diameter=2 * cam["radius"],
                                  **{k: r[k] for k in ("ls_counts", "ls_knots", "rls_counts", "rls_knots", "rls_run_start")})
        runs = [(m, {}) for m in _modes()] + [("emission_absorption", {"integrator": "exact"}), ("emission_absorption", {"integrator": "riemann"}),
                                              ("dsmip", {"dsmip_tf": "table"}), ("lmip", {"lmip_prominence": 0.0})]
        for mode, extra in runs:
            img = sample.render(mode, tf.core, lmip_threshold=0.3, **extra)
            prom = {k: v for k, v in extra.items() if k == "lmip_prominence"}  # the oracle follows the same rule
            ref = _core.oracle_render(data, src.spacing, list(cam["direction"]), list(cam["up"]), image_px=n, mode=mode, tf_points=list(tf.points),
                                      density_scale=tf.density_scale, step_vox=0.02, tie=tf.tie, lmip_threshold=0.3, **prom)
            p99, mx, ps = _errors(img, ref)
            label = mode + "".join(f" ({v})" for v in extra.values())
            rows.append({"dataset": name, "image_px": n, "mode": label, "p99_255": p99, "max_255": mx, "psnr_db": ps})
            print(f"modes {name} {label}: p99 {p99:.2f}/255, max {mx:.1f}/255, PSNR {ps:.1f} dB", flush=True)
    return rows


QUALITY_DATA = {
    "lidc_chest_ct": DATASETS["lidc_chest_ct"][:2],
    "embryo": DATASETS["embryo"][:2],
    "viscous_fingers": ("viscous_fingers_density_t60_64x64x64_float32.raw", (1.0, 1.0, 1.0)),
    "headsq_ct": ("headsq_ct_64x64x93_int16.raw", (3.2, 3.2, 1.5)),
}
# (label, build options): the old default ε, the quality target (the default) and the target for one TF.
QUALITY_RUNS = [("ε 0.005 (old default)", {"epsilon": 0.005}), ("45 dB, every preset (default)", {}),
                ("45 dB, one list (format 3)", {"_format": 3}), ("45 dB, ct_bone only", {"quality_tfs": ["ct_bone"]})]


@contextlib.contextmanager
def _store_format(version):
    """Builds write store format `version` (None: today's) meanwhile: format 3 holds each LS-PRI as
    one list, the reference the layers of format 4 are measured against."""
    import pixelray.store.writer as writer
    was = writer.FORMAT_VERSION
    writer.FORMAT_VERSION = version or was
    try:
        yield
    finally:
        writer.FORMAT_VERSION = was


def _volume_sizes(src, raw):
    """The volume's raw bytes, zstd-3 bytes and SZ3 bytes (error bound 1e-2 of the value range,
    through hdf5plugin, in 64³ chunks), what a user would ship to a client-side ray caster."""
    import h5py
    import hdf5plugin
    from numcodecs import Zstd  # type: ignore[import-untyped]

    out = {"raw": int(raw.nbytes), "zstd": len(Zstd(level=3).encode(np.ascontiguousarray(raw)))}
    with tempfile.TemporaryDirectory() as d:
        with h5py.File(Path(d) / "v.h5", "w") as f:
            ds = f.create_dataset("v", data=raw.astype(np.float32), chunks=tuple(min(64, n) for n in raw.shape),
                                  **hdf5plugin.SZ3(absolute=1e-2 * float(raw.max() - raw.min())))
            f.flush()
            out["sz3"] = int(ds.id.get_storage_size())
    return out


def _cached(key, make):
    """`make()`, kept in bench/results/cache/KEY.pkl for reruns (the oracle's images take minutes)."""
    import pickle

    f = RESULTS / "cache" / f"{key}.pkl"
    if f.exists():
        return pickle.loads(f.read_bytes())
    v = make()
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_bytes(pickle.dumps(v))
    return v


def _quality_refs(data, src, cams, tfs, args):
    """The oracle's emission–absorption image of each camera under each TF."""
    return {k: [_core.oracle_render(data, src.spacing, list(c["direction"]), list(c["up"]), image_px=args.quality_px, mode="emission_absorption",
                                    tf_points=list(tf.points), density_scale=tf.density_scale, tie=tf.tie, step_vox=args.quality_oracle_step)
                for c in cams] for k, tf in tfs.items()}


def _quality_mip_refs(data, src, cams, tf, args):
    """The oracle's MIP of each camera under `tf`."""
    return [_core.oracle_render(data, src.spacing, list(c["direction"]), list(c["up"]), image_px=args.quality_px, mode="mip",
                                tf_points=list(tf.points), density_scale=tf.density_scale, tie=tf.tie, step_vox=args.quality_mip_step) for c in cams]


def bench_quality(args):
    """Bytes per view at the quality target against the old default ε and the volume's own
    compressed sizes; the emission–absorption PSNR of each preset against the oracle."""
    from pixelray.tf import PRESETS

    rows, volumes = [], []
    n = args.quality_px
    tfs = {k: TransferFunction.load(k) for k in PRESETS}
    for name, (f, spacing) in QUALITY_DATA.items():
        src = pixelray.open_volume(DATA / f, spacing=spacing)
        data = load_normalised(src)
        vol = _core.Volume(data, src.spacing)
        raw = np.fromfile(DATA / f, dtype=src.dtype).reshape(src.shape)
        volumes.append({"dataset": name, "dims": list(raw.shape[::-1]), "dtype": str(src.dtype), **_volume_sizes(src, raw)})
        cams = level0_views(vol, n, args.quality_views)
        t0 = time.perf_counter()
        key = f"{name}-{n}-{args.quality_views}-{args.quality_oracle_step}"
        refs = _cached(f"quality-ea-{key}", lambda: _quality_refs(data, src, cams, tfs, args))
        mip_refs = _cached(f"quality-mip-{key}-{args.quality_mip_step}", lambda: _quality_mip_refs(data, src, cams, tfs["grey_ramp"], args))
        print(f"quality {name}: oracle {time.perf_counter() - t0:.0f} s", flush=True)
        for label, opts in QUALITY_RUNS:
            opts = dict(opts)
            fmt = opts.pop("_format", None)
            with tempfile.TemporaryDirectory() as d, _store_format(fmt):
                t0 = time.perf_counter()
                path = pixelray.build(src, out=Path(d) / "s.pri", level=0, image_px=n, progress=False, **opts)
                wall = time.perf_counter() - t0
                st = pixelray.open_store(path)
                b = st.build_params
                sizes: dict[str, float] = {}
                knots = hit = 0
                for v in st.views:
                    for k, nb in v.stored_bytes().items():
                        part = "mm" if k == "mm" else "rls" if k.startswith("rls") else "ls" if k.startswith("ls") else "other"
                        sizes[part] = sizes.get(part, 0) + nb / len(st.views)
                        if st.version >= 4 and k.startswith("ls_") and not k.startswith("ls_refine"):
                            # Format 4 on: the LS-PRI's base layer (the rest of `ls` is its refinement).
                            sizes["base"] = sizes.get("base", 0) + nb / len(st.views)
                    knots += int(v.stats["ls_knots"])
                    hit += int(v.stats["rays_hit"])
                psnr_tf = {k: math.inf for k in tfs}
                base_psnr = {k: math.inf for k in tfs}
                mip = []
                for i, c in enumerate(cams):
                    v = st.view(i)
                    assert np.allclose(v.camera["direction"], c["direction"])
                    sample = v.sample()
                    for k, tf in tfs.items():
                        psnr_tf[k] = min(psnr_tf[k], psnr(sample.render("emission_absorption", tf.core), refs[k][i]))
                    if st.version >= 4:
                        # The image a client draws from the MM-PRI and the base layer alone.
                        bc, bk = v.ls_base()
                        coarse = _core.ViewSample(v.mm(), ls_counts=bc, ls_knots=bk, tile_px=st.tile_px, diameter=float(st.camera_params["depth"]),
                                                  levels=1 << st.quant.scalar_bits)
                        for k, tf in tfs.items():
                            base_psnr[k] = min(base_psnr[k], psnr(coarse.render("emission_absorption", tf.core), refs[k][i]))
                    img = sample.render("mip", tfs["grey_ramp"].core)
                    mip.append(float(np.percentile(np.abs(img[..., 0].astype(np.float64) - mip_refs[i][..., 0]) * 255, 99)))
            summ = st.meta["summary"]
            per_view = (b.get("calibration") or {}).get("view_epsilon") or {}
            row = {"dataset": name, "run": label, "image_px": n, "epsilon": b["epsilon"], "epsilon_max": max(per_view.values(), default=b["epsilon"]),
                   "calibration": b.get("calibration"), "build_s": wall,
                   "views": len(cams), "bytes": sizes, "total_bytes": sum(v for k, v in sizes.items() if k != "base"),
                   # The store's bytes over the views it serves: half a view group where each
                   # view's antipode is derived (format 3).
                   "store_bytes_per_view": summ["stored_bytes"] / summ["views"], "stored_views": summ.get("stored_views", summ["views"]), "knots_per_hit_pixel": knots / max(1, hit),
                   "ls_bits_per_knot": 8 * sizes.get("ls", 0) * len(st.views) / max(1, knots),
                   "psnr_db": psnr_tf, "psnr_min_db": min(psnr_tf.values()), "mip_p99_255": max(mip), "format": st.version,
                   "base_epsilon": b.get("base_epsilon"), **({"base_psnr_db": base_psnr} if st.version >= 4 else {})}
            rows.append(row)
            print(f"quality {name} {label}: ε {b['epsilon']:g}, {row['store_bytes_per_view'] / 1e3:.0f} kB/view in the store, "
                  f"{row['total_bytes'] / 1e3:.0f} kB per view group (LS {sizes.get('ls', 0) / 1e3:.0f}, "
                  f"RLS {sizes.get('rls', 0) / 1e3:.0f}, MM {sizes.get('mm', 0) / 1e3:.0f}), worst EA {row['psnr_min_db']:.1f} dB, "
                  f"MIP p99 {row['mip_p99_255']:.2f}/255, build {wall:.1f} s", flush=True)
    return {"rows": rows, "volumes": volumes, "image_px": n, "oracle_step": args.quality_oracle_step, "mip_step": args.quality_mip_step}


def _entropy_bits(a):
    """Order-0 entropy of `a`'s values, bits per value."""
    _, c = np.unique(a, return_counts=True)
    p = c / c.sum()
    return float(-(p * np.log2(p)).sum())


def bench_coding(args):
    """How else a view's knots could be coded, in bits per knot against the store's own
    (zstd-1 of per-pixel depth deltas and scalar codes), on views of the default (quality
    target) store: zstd levels, byte shuffle, a trained dictionary, prediction of a knot's
    scalar from its left neighbour's spline, and the RLS-PRI stored, as a mask, or derived."""
    import zstandard
    from numcodecs import Zstd  # type: ignore[import-untyped]

    from pixelray.store.format import KNOT_CHUNK, split_depths

    def chunks(a):
        b = np.ascontiguousarray(a).tobytes()
        step = KNOT_CHUNK * a.itemsize
        return [b[i:i + step] for i in range(0, len(b), step)]

    def z(a, level=1):
        return sum(len(Zstd(level=level).encode(c)) for c in chunks(a))

    def shuffled(a):
        return np.ascontiguousarray(a.view(np.uint8).reshape(-1, a.itemsize).T).ravel()

    rows = []
    n = args.quality_px
    for name, (f, spacing) in QUALITY_DATA.items():
        src = pixelray.open_volume(DATA / f, spacing=spacing)
        with tempfile.TemporaryDirectory() as d:
            st = pixelray.open_store(pixelray.build(src, out=Path(d) / "s.pri", level=0, image_px=n, progress=False))
            views = []
            order = _core.tile_order(n, st.tile_px)
            for v in [v for v in st.views if v.antipode_of is None][:4]:
                # Each view's spline as one list per pixel, in the store's codes (16-bit depth
                # deltas, as format 3 held them): the codings below start from these.
                counts, knots = v.ls()
                a = {"counts": counts, "t": st.quant.encode_t(knots[:, 0], counts.ravel()[order]), "s": st.quant.encode_s(knots[:, 1])}
                views.append(a)
            eps = st.build_params["epsilon"]
            tile = st.tile_px
            # The RLS-PRI as format 1 stored it, of the first view (cast again: format 2 does not keep it).
            vol = _core.Volume(load_normalised(src), src.spacing)
            v0 = st.views[0]
            r = _core.cast_view(vol, list(v0.direction), list(v0.up), image_px=n, epsilon=eps, tile_px=tile)
            q = st.quant
            order = _core.tile_order(n, tile)
            rin = r["rls_counts"].ravel()[order].astype(np.uint32)
            rls_bytes = z(q.encode_t(r["rls_knots"][:, 0], rin)) + z(q.encode_s(r["rls_knots"][:, 1])) + z(r["rls_run_start"].astype(np.uint8))
            k0 = int(r["ls_counts"].sum())
            # As a mask over the LS segments: one bit per LS knot (whether the segment ending there is kept), zstd'd.
            c0, kn0 = v0.ls()
            counts_in = c0.ravel()[order].astype(np.int64)
            starts = np.concatenate(([0], np.cumsum(counts_in)))
            keep = np.zeros(len(kn0), np.uint8)
            s_ = kn0[:, 1]
            for i in range(len(counts_in)):
                a, b = starts[i], starts[i + 1]
                if b - a < 2:
                    continue
                run = s_[a:b]
                hi_ = np.maximum.accumulate(run)
                lo_ = np.minimum.accumulate(run)
                keep[a + 1:b] = (run[1:] > hi_[:-1]) | (run[1:] < lo_[:-1])
            mask_bytes = z(np.packbits(keep))
        K = sum(int(a["counts"].sum()) for a in views)
        t_all = [a["t"] for a in views]
        s_all = [a["s"] for a in views]
        base = sum(z(t) + z(s) for t, s in zip(t_all, s_all))
        row = {"dataset": name, "epsilon": eps, "views": len(views), "knots": K, "image_px": n}

        def bits(nb):
            return 8 * nb / K

        row["store_zstd1"] = bits(base)
        row["zstd3"] = bits(sum(z(t, 3) + z(s, 3) for t, s in zip(t_all, s_all)))
        row["zstd19"] = bits(sum(z(t, 19) + z(s, 19) for t, s in zip(t_all, s_all)))
        row["shuffle_t_zstd1"] = bits(sum(z(shuffled(t)) + z(s) for t, s in zip(t_all, s_all)))
        # Format 5: a byte per depth code, those of 255 or more stored whole beside.
        row["byte_t_zstd1"] = bits(sum(sum(map(z, split_depths(t, t.dtype))) + z(s) for t, s in zip(t_all, s_all)))
        # A dictionary trained on views 1..3's chunks, applied to view 0's (what a store-wide dictionary could give).
        samples = [c for t, s in zip(t_all[1:], s_all[1:]) for c in chunks(t) + chunks(s)]
        dic = zstandard.train_dictionary(112640, samples)
        cz = zstandard.ZstdCompressor(level=1, dict_data=dic)
        row["dictionary_view0"] = 8 * sum(len(cz.compress(c)) for c in chunks(t_all[0]) + chunks(s_all[0])) / int(views[0]["counts"].sum())
        row["plain_view0"] = 8 * (z(t_all[0]) + z(s_all[0])) / int(views[0]["counts"].sum())
        # Order-0 entropy of the scalar codes, and of their residual against the left neighbour's
        # spline at the same depth (view 0): what predicting from the neighbour could save at most.
        a = views[0]
        cnt = a["counts"].astype(np.int64)
        cin = cnt.ravel()[order]
        st0 = np.concatenate(([0], np.cumsum(cin)))
        where = np.empty(n * n, np.int64)
        where[order] = np.arange(n * n)
        tcode = np.zeros(len(a["t"]), np.int64)
        dt = a["t"].astype(np.int64)
        for i in range(len(cin)):
            tcode[st0[i]:st0[i + 1]] = np.cumsum(dt[st0[i]:st0[i + 1]])
        sc = a["s"].astype(np.int64)
        res = []
        for i in range(len(cin)):
            if cin[i] == 0:
                continue
            p = int(order[i])
            if p % n == 0:
                continue
            j = where[p - 1]
            if cin[j] < 2:
                continue
            tl, sl = tcode[st0[j]:st0[j + 1]], sc[st0[j]:st0[j + 1]]
            res.append(sc[st0[i]:st0[i + 1]] - np.rint(np.interp(tcode[st0[i]:st0[i + 1]], tl, sl)).astype(np.int64))
        res = np.concatenate(res)
        row["s_entropy"] = _entropy_bits(sc)
        row["s_left_residual_entropy"] = _entropy_bits(res)
        row["s_left_residual_zstd1"] = 8 * z(res.astype(np.int16 if q.scalar_bits > 8 else np.int8).view(np.uint16 if q.scalar_bits > 8 else np.uint8)) / len(res)
        row["s_zstd1"] = 8 * z(a["s"]) / len(a["s"])
        row["rls_stored_per_ls_knot"] = 8 * rls_bytes / k0
        row["rls_mask_per_ls_knot"] = 8 * mask_bytes / k0
        rows.append(row)
        print(f"coding {name}: ε {eps:g}, store {row['store_zstd1']:.2f} bits/knot, zstd-3 {row['zstd3']:.2f}, zstd-19 {row['zstd19']:.2f}, "
              f"shuffle t {row['shuffle_t_zstd1']:.2f}, dictionary {row['dictionary_view0']:.2f} (plain {row['plain_view0']:.2f}); "
              f"s: {row['s_zstd1']:.2f} bits zstd, entropy {row['s_entropy']:.2f}, left-residual entropy {row['s_left_residual_entropy']:.2f} "
              f"(zstd {row['s_left_residual_zstd1']:.2f}); RLS stored {row['rls_stored_per_ls_knot']:.2f}, as a mask {row['rls_mask_per_ls_knot']:.2f} "
              "bits per LS knot", flush=True)
    return rows


OFFSAMPLE_DATA = {
    "lidc_chest_ct": DATASETS["lidc_chest_ct"],
    "viscous_fingers": ("viscous_fingers_density_t60_64x64x64_float32.raw", (1.0, 1.0, 1.0), "hot"),
}


def bench_warp_px(args):
    """Views between the samples at other image sizes: offsample's error against the angle to
    the nearest sample (offsample.error_vs_angle) at each of `--warp-px`."""
    import offsample

    out = {"rows": [], "oracle_step": args.off_oracle_step}
    for n in args.warp_px:
        for name, (f, spacing, tfname) in OFFSAMPLE_DATA.items():
            src = pixelray.open_volume(DATA / f, spacing=spacing)
            data = load_normalised(src)
            vol = _core.Volume(data, src.spacing)
            rows, out["spacing_deg"] = offsample.error_vs_angle(name, src, data, vol, TransferFunction.load(tfname), n, args.off_oracle_step)
            out["rows"] += [{**r, "image_px": n} for r in rows]
    return out


def bench_offsample(args):
    import offsample

    out = {"angle": [], "ortho3": [], "ortho3_sizes": [], "image_px": args.off_px, "oracle_step": args.off_oracle_step}
    for name, (f, spacing, tfname) in OFFSAMPLE_DATA.items():
        src = pixelray.open_volume(DATA / f, spacing=spacing)
        data = load_normalised(src)
        vol = _core.Volume(data, src.spacing)
        tf = TransferFunction.load(tfname)
        rows, out["spacing_deg"] = offsample.error_vs_angle(name, src, data, vol, tf, args.off_px, args.off_oracle_step)
        out["angle"] += rows
        raw = int(np.prod(src.shape)) * src.dtype.itemsize
        o_rows, sizes = offsample.ortho3_rows(name, src, data, vol, tf, args.off_px, args.off_oracle_step, raw)
        out["ortho3"] += o_rows
        out["ortho3_sizes"].append(sizes)
        if name == "lidc_chest_ct":
            out["lsi_timing"] = offsample.lsi_timing(vol, tf, args.off_px, args.repeats)
    return out


def bench_web(args):
    name = "lidc_chest_ct"
    f, spacing, tfname = DATASETS[name]
    work = Path(tempfile.mkdtemp(prefix="pixelray-web-bench-"))
    stores = work / "stores"
    stores.mkdir()
    src = pixelray.open_volume(DATA / f, spacing=spacing)
    # Stores as a default build makes them (the quality target chooses ε).
    pixelray.build(src, out=stores / name, level=0, image_px=512, progress=False)
    # A 16-bit copy (×257) for the view decode in the worker: 16-bit codes, about twice the bytes.
    raw16 = work / f.replace(name, f"{name}_x257").replace("_uint8.raw", "_uint16.raw")
    (np.fromfile(DATA / f, "<u1").astype("<u2") * np.uint16(257)).tofile(raw16)
    pixelray.build(pixelray.open_volume(raw16, spacing=spacing), out=stores / f"{name}_u16", level=0, image_px=512, progress=False)
    # The same default build at 1024² for the wire figures (each mode's first images on the simulated link),
    # and at 512² as store format 3 wrote it (one list per pixel, no base layer): the reference in the same run.
    pixelray.build(src, out=stores / f"{name}_1024", level=0, image_px=1024, progress=False)
    with _store_format(3):
        pixelray.build(src, out=stores / f"{name}_f3", level=0, image_px=512, progress=False)
    from pixelray.server import Served

    out = work / "web.json"
    with Served(stores) as fast, Served(stores, "--throttle", "50,40") as slow:
        subprocess.run(["node", str(ROOT / "bench" / "web_bench.mjs"), "--url", fast, "--throttled-url", slow, "--out", str(out),
                        "--decode-stores", f"{name},{name}_u16,{name}_f3", "--wire-stores", f"{name},{name}_f3,{name}_1024"],
                       check=True, capture_output=True, text=True, timeout=2400)
    res = json.loads(out.read_text())
    # The CPU reference on the same view and TF (the client samples the TF at 1,024 entries).
    st = pixelray.open_store(stores / name)
    v = st.view(res["view"])
    sample = v.sample()
    tf = TransferFunction.from_dict({**TransferFunction.load(tfname).to_dict(), "table_size": 1024}, "bench")
    cpu = {}
    for mode, gpu_ms in res["frames"].items():
        sample.render(mode, tf.core)
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            sample.render(mode, tf.core)
            times.append(time.perf_counter() - t0)
        cpu[mode] = min(times) * 1e3
        print(f"web frame {mode}: SwiftShader {gpu_ms:.1f} ms, CPU reference {cpu[mode]:.1f} ms (ratio {gpu_ms / cpu[mode]:.2f})", flush=True)
    res["cpu_ms"] = cpu
    # Static bytes of the client a first visit loads (page, app and worker scripts, the zstd decoder).
    dist = ROOT / "python" / "pixelray" / "web"
    static = (dist / "index.html").stat().st_size + sum(p.stat().st_size for p in (dist / "assets").glob("*.js")
                                                        if p.name.startswith(("index-", "fetch.worker-", "zstd.worker-", "zstddec-", "chunk-")))
    res["static_bytes"] = static
    res["epsilon"] = st.build_params["epsilon"]
    for key in ("loopback", "throttled", "loopback_ea", "throttled_ea"):
        best = min(r["first_image_ms"] for r in res[key])
        own = min(r["first_mode_image_ms"] for r in res[key])
        full = min(r["full_mode_image_ms"] for r in res[key])
        print(f"web first image {key}: {best:.0f} ms (runs {[round(r['first_image_ms']) for r in res[key]]}), the mode's own {own:.0f} ms, "
              f"from the whole data {full:.0f} ms, "
              f"{res[key][0]['data_bytes_at_first_image'] / 1e3:.0f} kB store data + {static / 1e3:.0f} kB client", flush=True)
    for w in res.get("wire", []):
        print(f"web wire {w['store']} {w['mode']}: first image {w['first_ms']:.0f} ms, the mode's {w['mode_ms']:.0f} ms ({w['mode_bytes'] / 1e3:.0f} kB), "
              f"whole {w['full_ms']:.0f} ms ({w['full_bytes'] / 1e3:.0f} kB)", flush=True)
    print(f"web GPU bytes per view: {res['view_bytes']}", flush=True)
    print(f"web between samples: {res.get('between')}", flush=True)
    for d in res.get("decode", []):
        print(f"web decode {d['store']} view {d['view']}: {d['reply_ms']:.0f} ms to the decoded view ({d['fetch_ms']:.0f} ms to the last byte), "
              f"{d['bytes'] / 1e6:.1f} MB, {d['knots'] / 1e6:.2f} M knots", flush=True)
    shutil.rmtree(work, ignore_errors=True)
    return res


def _scaled_zarr(path, n, dtype="<u2"):
    """Embryo (real data) resampled trilinearly to n³ and written as a chunked Zarr array of
    `dtype` (the bench's stand-in for a large 16-bit volume), in slabs of 64 z-planes."""
    import zarr

    _, data, _, _ = load("embryo")
    data = data.astype(np.float32)
    a = zarr.create_array(str(path), shape=(n, n, n), chunks=(64, 64, 64), dtype=dtype, fill_value=0, overwrite=True)

    def axis(m):
        x = np.linspace(0, m - 1, n)
        i0 = np.minimum(np.floor(x).astype(int), m - 2)
        return i0, (x - i0).astype(np.float32)

    (z0i, zw), (y0i, yw), (x0i, xw) = axis(data.shape[0]), axis(data.shape[1]), axis(data.shape[2])
    top = float(np.iinfo(np.dtype(dtype)).max)
    for z0 in range(0, n, 64):
        zi, w = z0i[z0:z0 + 64], zw[z0:z0 + 64, None, None]
        slab = data[zi] * (1 - w) + data[zi + 1] * w
        slab = slab[:, y0i] * (1 - yw[None, :, None]) + slab[:, y0i + 1] * yw[None, :, None]
        slab = slab[:, :, x0i] * (1 - xw) + slab[:, :, x0i + 1] * xw
        a[z0:z0 + 64] = np.clip(slab * top, 0, top).astype(dtype)
    return path


def _timed_build(volume, out, extra, env=None, value_range="0,65535"):
    """`pixelray build` end to end as a user runs it: wall time, peak RSS, the store's summary."""
    cmd = ["/usr/bin/time", "-f", "%e %M", str(ROOT / ".venv" / "bin" / "pixelray"), "build", str(volume), "--out", str(out), "--overwrite",
           *(["--value-range", value_range] if value_range else []), "--no-progress", *extra]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"build failed: {r.stderr[-2000:]}")
    _, rss_kb = r.stderr.strip().splitlines()[-1].split()
    summary = json.loads((Path(out) / "zarr.json").read_text())["attributes"]["pixelray"]["summary"]
    return wall, int(rss_kb) * 1024, summary


def bench_scale(args):
    """Brick-major builds of one volume resampled to n³ (16-bit Zarr), level 0, 512²: whole
    command wall time per view, throughput in samples along rays per second, bytes read, peak
    RSS; and one worker process against two at 256³."""
    rows = []
    with tempfile.TemporaryDirectory(dir=str(ROOT)) as d:
        d = Path(d)
        for n in args.scale_sizes:
            vol = _scaled_zarr(d / f"v{n}.zarr", n)
            vol_bytes = n ** 3 * 2
            out = d / f"s{n}.pri"
            wall, rss, summ = _timed_build(vol, out, ["--level", "0", "--image-px", "512", "--brick", "128"])
            views = summ["views"]
            st = pixelray.open_store(out)
            raw = sum(int(v._group.attrs["raw_knots"]) for v in st.views if v.antipode_of is None)
            row = {"n": n, "views": views, "wall_s": wall, "per_view_s": wall / views, "build_s": summ["last_build_seconds"], "peak_rss": rss,
                   "bytes_read": summ["last_build_bytes_read"], "volume_bytes": vol_bytes, "passes": summ["last_build_passes"],
                   "bytes_per_view": summ["bytes_per_view"], "samples_per_s": raw / summ["last_build_seconds"]}
            rows.append(row)
            print(f"scale {n}³: {wall:.1f} s for {views} views ({row['per_view_s']:.2f} s/view), {row['samples_per_s'] / 1e6:.1f} M samples/s, "
                  f"read {row['bytes_read'] / vol_bytes:.3f}× the volume, peak RSS {rss / 2**20:.0f} MiB, {row['bytes_per_view'] / 1e6:.2f} MB/view", flush=True)
        n = 256
        vol = d / f"v{n}.zarr"
        if not vol.exists():
            _scaled_zarr(vol, n)
        workers = {}
        for w in (1, 2):
            wall, rss, summ = _timed_build(vol, d / f"w{w}.pri", ["--level", "0", "--image-px", "512", "--brick", "128", "--workers", str(w),
                                                                  "--threads-per-worker", "1", "--memory-limit", "1.5GiB"])
            workers[w] = {"wall_s": wall, "build_s": summ["last_build_seconds"], "peak_rss_client": rss}
            print(f"scale workers {w}: {wall:.1f} s ({summ['last_build_seconds']:.1f} s building)", flush=True)
    return {"sizes": rows, "workers": workers}


def _peak_rss_tree(proc, peaks):
    """Poll `proc` and its descendants every 0.2 s; `peaks[pid] = (name, largest RSS)`."""
    import psutil

    try:
        root = psutil.Process(proc.pid)
    except psutil.Error:
        return
    while proc.poll() is None:
        try:
            for p in [root, *root.children(recursive=True)]:
                try:
                    rss = p.memory_info().rss
                    name = " ".join(p.cmdline()[1:4])[:60]
                except psutil.Error:
                    continue
                if rss > peaks.get(p.pid, ("", 0))[1]:
                    peaks[p.pid] = (name, rss)
        except psutil.Error:
            pass
        time.sleep(0.2)


def _zstd_bytes(path):
    """The Zarr volume at `path` compressed losslessly with zstd level 3, chunk by chunk (64³)."""
    import zarr
    from numcodecs import Zstd

    a = zarr.open_array(str(path), mode="r")
    codec = Zstd(level=3)
    total = 0
    for z0 in range(0, a.shape[0], 64):
        slab = np.ascontiguousarray(a[z0:z0 + 64])
        for y0 in range(0, a.shape[1], 64):
            for x0 in range(0, a.shape[2], 64):
                total += len(codec.encode(np.ascontiguousarray(slab[:, y0:y0 + 64, x0:x0 + 64])))
    return total


#: The stages a build's summary times (task seconds, summed over threads).
STAGES = ("read", "normalise", "cast", "pack", "merge", "encode", "write")


def _vtk_views(vtk_python, raw, dtype, dims, spacing, value_range, cams, repeats=2):
    """VTK's composite render of each camera with the thin ramp (whole rays), best of `repeats`."""
    tf = {"points": [[0, 0, 0, 0, 0], [1, 1, 1, 1, 1]], "density_scale": 0.002}
    best, info = [], {}
    for cam in cams:
        req = {"volume": str(raw), "dims": dims, "dtype": dtype, "spacing": list(spacing), "value_range": list(value_range), "tf_points": tf["points"],
               "density_scale": tf["density_scale"], "image_px": 512, "step_world": 0.5 * min(spacing), "center": list(cam["center"]),
               "radius": cam["radius"], "direction": list(cam["direction"]), "up": list(cam["up"]), "repeats": repeats, "mode": "composite"}
        with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
            json.dump(req, f)
        env = dict(os.environ, VTK_DEFAULT_OPENGL_WINDOW="vtkEGLRenderWindow")
        out = subprocess.run([vtk_python, str(ROOT / "bench" / "vtk_peer.py"), f.name], capture_output=True, text=True, env=env, check=True)
        os.unlink(f.name)
        v = json.loads(out.stdout.strip().splitlines()[-1])
        best.append(min(v["render_s"]))
        info = {"vtk_version": v["vtk_version"], "vtk_threads": v["threads"]}
    return best, info


def bench_e2e(args, vtk_python):
    """`pixelray build --level 0 --image-px 512` end to end (the command's wall time over the
    views it wrote) on embryo, lidc_chest_ct and embryo resampled to 1024³ (16-bit Zarr), with
    the build's own breakdown by stage; against VTK's composite render of the same views (thin
    ramp, whole rays) in the same run, both on every core of this machine."""
    rows = []
    with tempfile.TemporaryDirectory(dir=str(ROOT)) as d:
        d = Path(d)
        vols = [(name, DATA / DATASETS[name][0], DATASETS[name][1], None) for name in ("embryo", "lidc_chest_ct")]
        vols.append(("embryo 1024³ u16", _scaled_zarr(d / "v1024.zarr", 1024), (1.0, 1.0, 1.0), "0,65535"))
        for name, path, spacing, vr in vols:
            src = pixelray.open_volume(path, spacing=spacing)
            extra = ["--level", "0", "--image-px", "512", "--spacing", ",".join(str(v) for v in spacing)]
            wall, rss, summ = _timed_build(path, d / "s.pri", extra, value_range=vr)
            views = summ["views"]
            row = {"volume": name, "dims": [src.shape[2], src.shape[1], src.shape[0]], "dtype": src.dtype.name, "views": views, "wall_s": wall,
                   "per_view_s": wall / views, "peak_rss": rss, "stages_per_view_s": {k: summ["last_build_stage_seconds"].get(k, 0.0) / views for k in STAGES},
                   "cores": os.cpu_count()}
            if vtk_python:
                raw = path
                if path.suffix == ".zarr":
                    raw = d / "v.raw"
                    import zarr

                    a = zarr.open_array(str(path), mode="r")
                    with open(raw, "wb") as f:
                        for z0 in range(0, a.shape[0], 64):
                            f.write(np.ascontiguousarray(a[z0:z0 + 64]).tobytes())
                st = pixelray.open_store(d / "s.pri")
                vol_dims = st.meta["volume"]["dims"]
                cams = [_core.camera(vol_dims, list(spacing), [-float(c) for c in v], None, 512) for v in _core.view_sphere("icosahedron", 0)[0][:args.views]]
                lo, hi = st.meta["volume"]["value_range"]
                vt, info = _vtk_views(vtk_python, raw, src.dtype.str, vol_dims, spacing, (lo, hi), cams)
                row.update({"vtk_per_view_s": float(np.mean(vt)), "vtk_all_s": vt, **info})
                row["ratio"] = row["per_view_s"] / row["vtk_per_view_s"]
                if raw != path:
                    os.unlink(raw)
            shutil.rmtree(d / "s.pri", ignore_errors=True)
            if int(np.prod(src.shape)) <= 64 << 20:
                # The same build at 1024²: memory grows with a tile's raw knots and a view's codes.
                w2, rss2, summ2 = _timed_build(path, d / "s.pri", [*extra[:-4], "--image-px", "1024", *extra[-2:]], value_range=vr)
                row.update({"wall_1024_s": w2, "per_view_1024_s": w2 / summ2["views"], "peak_rss_1024": rss2,
                            "bytes_per_view_1024": summ2["bytes_per_view"]})
                shutil.rmtree(d / "s.pri", ignore_errors=True)
            rows.append(row)
            print(f"e2e {name}: {wall:.1f} s for {views} views ({row['per_view_s']:.2f} s/view)"
                  + (f", VTK {row['vtk_per_view_s']:.2f} s/view, ratio {row['ratio']:.2f}" if vtk_python else "")
                  + ", stages/view " + ", ".join(f"{k} {v:.2f}" for k, v in row["stages_per_view_s"].items()), flush=True)
    return rows


def bench_ondemand(args):
    """On-demand view samples (`pixelray serve --volume`): embryo resampled to n³ (16-bit Zarr),
    a level-0 store at 512², then requests at directions between its samples over HTTP; the
    time from the POST to the sample written, and to its bytes fetched (mm + LS-PRI) over
    loopback. The first request runs while the server still reads its bricks; the others are
    warm. With 1024 in the sizes, also the level-1 build of that volume on 2 local workers at
    --memory-limit 1.5GiB: wall time, peak RSS per process, bytes read, bytes per view vs the
    volume's zstd size."""
    import urllib.request

    from pixelray.server import Served

    def get(url, data=None):
        req = urllib.request.Request(url, data=data, method="POST" if data is not None else "GET", headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=600) as r:
            return r.read()

    rows, big = [], None
    with tempfile.TemporaryDirectory(dir=str(ROOT)) as d:
        d = Path(d)
        for n in args.ondemand_sizes:
            vol = _scaled_zarr(d / f"v{n}.zarr", n)
            out = d / f"s{n}.pri"
            wall, rss, summ = _timed_build(vol, out, ["--level", "0", "--image-px", "512", "--brick", "128"])
            st = pixelray.open_store(out)
            # Level-1 directions: each between level-0 samples.
            dirs, lvls, _ = pixelray._core.view_sphere("icosahedron", 1)
            between = [[-float(c) for c in v] for v, lv in zip(dirs, lvls) if lv == 1][:4]
            times = []
            with Served(out, "--volume") as url:
                for k, dvec in enumerate(between):
                    t0 = time.perf_counter()
                    job = json.loads(get(url + f"api/datasets/{out.name}/views", json.dumps({"direction": dvec, "client": f"bench{k}"}).encode()))
                    while job["status"] in ("queued", "running"):
                        time.sleep(0.01)
                        job = json.loads(get(url + f"api/datasets/{out.name}/views/{job['job']}"))
                    t_written = time.perf_counter() - t0
                    assert job["status"] == "done", job
                    vid = job["view"]["id"] - 1_000_000
                    files = [f for a in ("mm", "ls_counts", "ls_t", "ls_s") for f in (out / "ondemand" / f"{vid:06d}" / a).rglob("*") if f.is_file()]
                    got = sum(len(get(url + f"stores/{out.name}/" + f.relative_to(out).as_posix())) for f in files)
                    t_fetched = time.perf_counter() - t0
                    times.append({"written_s": t_written, "fetched_s": t_fetched, "bytes": got, "compute_s": job.get("compute_seconds")})
                    print(f"ondemand {n}³ request {k}: written {t_written:.2f} s, fetched {t_fetched:.2f} s ({got / 1e6:.2f} MB)", flush=True)
            rows.append({"n": n, "build_wall_s": wall, "build_views": summ["views"], "build_per_view_s": wall / summ["views"], "build_peak_rss": rss,
                         "requests": times})
            if n >= 1024:
                zbytes = _zstd_bytes(vol)
                cmd = [str(ROOT / ".venv" / "bin" / "pixelray"), "build", str(vol), "--out", str(d / "w2.pri"), "--overwrite", "--value-range", "0,65535",
                       "--no-progress", "--level", "1", "--image-px", "512", "--brick", "128", "--workers", "2", "--threads-per-worker", "1",
                       "--memory-limit", "1.5GiB"]
                peaks: dict = {}
                t0 = time.perf_counter()
                proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                poll = threading.Thread(target=_peak_rss_tree, args=(proc, peaks))
                poll.start()
                so, se = proc.communicate()
                poll.join()
                bwall = time.perf_counter() - t0
                if proc.returncode != 0:
                    raise RuntimeError(f"2-worker build failed: {se[-2000:]}")
                bs = pixelray.open_store(d / "w2.pri").meta["summary"]
                workers = sorted((r for name, r in peaks.values() if "distributed" in name or "spawn" in name or "multiprocessing" in name), reverse=True)
                big = {"n": n, "wall_s": bwall, "views": bs["views"], "per_view_s": bwall / bs["views"], "bytes_read": bs["last_build_bytes_read"],
                       "volume_bytes": n ** 3 * 2, "bytes_per_view": bs["bytes_per_view"], "zstd_bytes": zbytes, "passes": bs["last_build_passes"],
                       "stage_seconds": bs.get("last_build_stage_seconds"),
                       "peak_rss": {str(pid): {"cmd": name, "rss": r} for pid, (name, r) in peaks.items()}, "worker_peaks": workers[:2]}
                print(f"1024³ level 1, 2 workers: {bwall:.0f} s ({big['per_view_s']:.2f} s/view), read {big['bytes_read'] / big['volume_bytes']:.3f}×, "
                      f"worker peaks {[f'{w / 2**20:.0f} MiB' for w in workers[:2]]}, {bs['bytes_per_view'] / 1e6:.2f} MB/view vs zstd volume "
                      f"{zbytes / 1e6:.1f} MB", flush=True)
    return {"sizes": rows, "cluster": big}


def machine():
    cpu = ""
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    # The bench's own summary (rewritten by every run) does not make the measured code dirty.
    status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":!bench/RESULTS.md"],
                            capture_output=True, text=True, cwd=ROOT).stdout
    dirty = bool(status.strip())
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "commit": commit + ("+dirty" if dirty else ""),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}


# The summary's sections, in order, by the result they show and their title's start.
SECTIONS = [("scale", "## Scale"), ("e2e", "## Build end to end"), ("ondemand", "## On demand"), ("build", "## Build time"), ("rd", "## Rate–distortion"), ("quality", "## Bytes per view at the quality target"), ("coding", "## Knot coding"), ("fidelity", "## MIP fidelity"),
            ("tables", "## Range-max table costs"), ("tfedit", "## TF edit"), ("preint", "## Emission–absorption representations"), ("preint_fidelity", "## Pre-integration against the exact integral"), ("decode", "## A new view"), ("modes", "## Fidelity of every mode"),
            ("offsample", "## Views between the samples"), ("warp_px", "## Warps at other image sizes"), ("web", "## The browser client"),
            ("serve", "## Serving under load"), ("fuzz", "## Fuzzing"), ("drag", "## Input to frame while dragging")]


def md_sections(text):
    """The summary's sections (title line to the next title) by result key, and what runs measured them."""
    parts = text.split("\n## ")
    out = {}
    for part in parts[1:]:
        body = "## " + part.rstrip("\n") + "\n"
        key = next((k for k, title in SECTIONS if body.startswith(title)), None)
        if key:
            out[key] = body
    prov = {}
    for line in parts[0].splitlines():
        if line.startswith("Sections and the run that measured them"):
            listed = line.split(": ", 1)[1].split(". Machines differ", 1)[0]
            for item in listed.rstrip(".").split("; "):
                k, _, v = item.partition(": ")
                prov[k] = v
    return out, prov


def _best_median(ms):
    """`best / median` of times in ms, as the summary's tables give them."""
    return f"{min(ms):.0f} / {statistics.median(ms):.0f}"


def write_summary(res, kept=None):
    """Write bench/RESULTS.md from `res`, with the sections in `kept` (markdown, by key) where
    `res` has no result for them."""
    m = res["machine"]
    L = ["# Benchmark results (latest run)", "",
         f"Latest run: {m['cpu']}, {m['cores']} cores; Python {m['python']}; commit {m['commit']}; {m['date']}.",
         "Command: `make bench` (raw JSON in bench/results/, not committed).", ""]
    if res.get("provenance"):
        L += ["Sections and the run that measured them (`--only` reruns one section and keeps the others): "
              + "; ".join(f"{k}: {v}" for k, v in sorted(res["provenance"].items())) + ". "
              "Machines differ between sections: compare timings within a section, where VTK ran in the same run.", ""]
    if res.get("scale"):
        sc = res["scale"]
        L += ["## Scale: brick-major builds end to end (`pixelray build`, level 0, 512², brick 128, local threads)", "",
              "Embryo resampled to n³ and written as 16-bit Zarr (64³ chunks); each figure is the whole command's wall time, from start to the "
              "finished store. Samples/s counts the knots the cast produced along the rays (before simplification), per second of build.", "",
              "| volume | views | wall (s) | s/view | M samples/s | bytes read / volume | passes | peak RSS (MiB) | store MB/view |", "|---|---|---|---|---|---|---|---|---|"]
        for r in sc["sizes"]:
            L.append(f"| {r['n']}³ u16 | {r['views']} | {r['wall_s']:.1f} | {r['per_view_s']:.2f} | {r['samples_per_s'] / 1e6:.1f} | "
                     f"{r['bytes_read'] / r['volume_bytes']:.3f} | {r['passes']} | {r['peak_rss'] / 2**20:.0f} | {r['bytes_per_view'] / 1e6:.2f} |")
        w = sc["workers"]
        L += ["", f"Workers at 256³ (`--workers N --threads-per-worker 1 --memory-limit 1.5GiB`): one {w['1']['wall_s'] if '1' in w else w[1]['wall_s']:.1f} s, "
              f"two {w['2']['wall_s'] if '2' in w else w[2]['wall_s']:.1f} s wall.", ""]
    if res.get("e2e"):
        L += ["## Build end to end vs VTK (`pixelray build --level 0 --image-px 512`, 12 views, local threads)", "",
              "The command's wall time, from start to the finished store, over the views it wrote; VTK's composite render of the first "
              f"views (`--views`) with a thin ramp (opacity 0 at scalar 0, density 0.002: whole rays, as a TF-independent build sees them), best "
              "of 2 each, averaged; both use every core of this machine. Stages are the build's own task seconds per view, summed over "
              "threads (`last_build_stage_seconds` in the store's summary): read and normalise a brick, cast (with the in-brick "
              "simplification), pack the parts, merge a view's tiles (join, RLS-PRI), encode (quantise), write (zarr: zstd, crc32c, files).", "",
              "| volume | dims | dtype | wall (s) | s/view | VTK s/view | ratio | " + " | ".join(STAGES) + " | peak RSS (MiB) | at 1024²: s/view | peak RSS (MiB) |",
              "|---|---|---|---|---|---|---|" + "---|" * len(STAGES) + "---|---|---|"]
        nan = float("nan")
        for r in res["e2e"]:
            st = r["stages_per_view_s"]
            L.append(f"| {r['volume']} | {'×'.join(str(v) for v in r['dims'])} | {r['dtype']} | {r['wall_s']:.1f} | {r['per_view_s']:.2f} | "
                     f"{r.get('vtk_per_view_s', nan):.2f} | **{r.get('ratio', nan):.2f}** | " + " | ".join(f"{st[k]:.2f}" for k in STAGES)
                     + f" | {r['peak_rss'] / 2**20:.0f} | {r.get('per_view_1024_s', nan):.2f} | {r.get('peak_rss_1024', nan) / 2**20:.0f} |")
        L.append("")
    if res.get("ondemand"):
        od = res["ondemand"]
        L += ["## On demand: view samples computed where the user stops (`pixelray serve STORE --volume`)", "",
              "Embryo resampled to n³ (16-bit Zarr), a level-0 store at 512² (its build time end to end, 2 threads), then four POSTs at level-1 directions "
              "(between the samples) over loopback, one after another: the time from the POST to the sample written (polled every 10 ms), and to its "
              "MM-PRI and LS-PRI bytes fetched. Request 1 runs while the server still reads its bricks into memory.", "",
              "| volume | level-0 build (s/view) | request | written (s) | fetched (s) | MB |", "|---|---|---|---|---|---|"]
        for r in od["sizes"]:
            for k, q in enumerate(r["requests"]):
                L.append(f"| {r['n']}³ u16 | {r['build_per_view_s']:.2f} | {k + 1} | {q['written_s']:.2f} | {q['fetched_s']:.2f} | {q['bytes'] / 1e6:.2f} |")
        if od.get("cluster"):
            c = od["cluster"]
            peaks = ", ".join(f"{w / 2**20:.0f} MiB" for w in c["worker_peaks"])
            L += ["", f"{c['n']}³ u16, level 1 ({c['views']} views, 512²) on `--workers 2 --threads-per-worker 1 --memory-limit 1.5GiB`: "
                  f"{c['wall_s']:.0f} s wall ({c['per_view_s']:.2f} s/view), bytes read {c['bytes_read'] / c['volume_bytes']:.3f}× the volume, "
                  f"{c.get('passes', '?')} pass(es), peak RSS per worker {peaks}, {c['bytes_per_view'] / 1e6:.2f} MB per view against "
                  f"{c['zstd_bytes'] / 1e6:.1f} MB for the whole volume in zstd-3."]
        L.append("")
    if res.get("build"):
        L += ["## Build time per view at 512², one cast for MM + LS (+ RLS), vs VTK in the same run", "",
              "VTK renders the same view with the CT preset (its space leaping skips what that TF makes transparent, and rays stop at opacity 0.99), "
              "with the grey-ramp preset (opacity above 0 wherever the scalar is, density 0.05: most rays still stop early) and with a thin ramp "
              "(opacity 0 at scalar 0, density 0.002: no ray stops early, each ray is integrated wherever its scalar is above 0, as a TF-independent PRI build "
              "must see all of it). Our build does not depend on the TF.", "",
              "`ours` casts MM + LS + RLS, the default build; `MM + LS` leaves the RLS-PRI out, as the issue defines the figure. Both include the knots at the "
              "true peaks and keep the significant extrema exact (both on by default), and take the MM-PRI from the knots' min and max, as the issue defines it; "
              "`no peaks` is `MM + LS` without the peaks and pins (`build --no-peaks`); `exact MM` is `MM + LS` with the MM-PRI from the exact extrema of the "
              "trilinear field along each ray (`build --exact-mm`). Ratios are ours / VTK. "
              + (f"Each time is the best over {res['build'][0]['repeats']} rounds (`--repeats`), VTK's too (two renders a round): a round runs each of our casts, "
                 "then each of VTK's renders, so that both sides sample the machine's speed as it drifts." if "repeats" in res["build"][0] else ""), "",
              "| dataset | view | ours (s) | MM + LS (s) | no peaks (s) | exact MM (s) | Mrays/s | VTK ct_bone (s) | VTK grey ramp (s) | VTK thin ramp (s) "
              "| MM + LS / thin | MM + LS / ct_bone | exact MM / thin | exact MM / ct_bone | no peaks / thin | ours / thin | store write (s) | knots/ray raw → LS |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in res["build"]:
            nan = float("nan")
            L.append(f"| {r['dataset']} | {r['view']} | {r['ours_s']:.3f} | {r.get('mmls_s', nan):.3f} | {r.get('mmls_nopeaks_s', nan):.3f} | "
                     f"{r.get('mmls_exact_s', nan):.3f} | {r['ours_rays_per_s'] / 1e6:.2f} | {r.get('vtk_s', nan):.3f} | {r.get('vtk_grey_s', nan):.3f} | "
                     f"{r.get('vtk_thin_s', nan):.3f} | **{r.get('vtk_thin_mmls_ratio', nan):.2f}** | {r.get('vtk_mmls_ratio', nan):.2f} | "
                     f"{r.get('vtk_thin_exact_ratio', nan):.2f} | {r.get('vtk_exact_ratio', nan):.2f} | {r.get('vtk_thin_nopeaks_ratio', nan):.2f} | "
                     f"{r.get('vtk_thin_ratio', nan):.2f} | {r['write_s']:.3f} | "
                     f"{r['raw_knots'] / max(1, r['rays_hit']):.0f} → {r['ls_knots'] / max(1, r['rays_hit']):.1f} |")
        L.append("")
    if res.get("rd"):
        L += [f"## Rate–distortion at {res['rd'][0]['image_px']}² (emission–absorption PSNR vs the oracle, ct_bone)", "",
              "Every method keeps each ray's significant extrema (swings ≥ 2ε) at their exact values, as the default build does; "
              "`lokovic_veach (no pins)` lets them move by up to ε.", "",
              "| dataset | method | ε | knots/pixel | LS bytes/knot | stored kB/view | PSNR (dB) |", "|---|---|---|---|---|---|---|"]
        for r in res["rd"]:
            L.append(f"| {r['dataset']} | {r['method']} | {r['epsilon']} | {r['knots_per_pixel']:.1f} | {r['ls_bytes_per_knot']:.2f} | "
                     f"{r['stored_bytes_per_view'] / 1e3:.0f} | {r['ea_psnr_db']:.2f} |")
        L.append("")
        L += ["MM-PRI stored bytes per pixel: " + ", ".join(f"{r['dataset']} {r['mm_bytes_per_pixel']:.3f}" for r in res["mm"]), ""]
    if res.get("quality"):
        q = res["quality"]
        L += [f"## Bytes per view at the quality target ({q['image_px']}², level 0, `pixelray build` defaults otherwise)", "",
              "Each store built end to end by `pixelray.build` (12 views). `store kB/view`: the store's bytes over the views it serves "
              "(format 3 stores one view of each antipodal pair: 6 groups); `kB/group` and its parts: the mean view group, what a client "
              "downloads for a view it does not hold (MM-PRI, LS-PRI, RLS-PRI, which format 2 no longer stores). PSNR: emission–absorption of the first "
              f"{q['rows'][0]['views']} views against the float64 oracle (step {q['oracle_step']} voxel), the worst view under each preset; "
              f"MIP p99: the MM-PRI's MIP (grey ramp) against the oracle at step {q.get('mip_step', 0.02)}, worst view. "
              "ε: the calibration chooses one for each stored view (precompute/quality.py), the smallest to the largest. "
              "`45 dB, ct_bone only` calibrates for that TF alone (`--quality-tf ct_bone`): its row's worst-preset PSNR is not its target. "
              "The default build is format 5: each LS-PRI in two layers (format 4; docs/store-format.md, \"Layers\"), their depth codes a byte "
              "each (\"Depth codes\"); `one list (format 3)` is the default build "
              "written as format 3 did, one list per pixel. `first stage`: the MM-PRI and the base layer, what a client draws the spline modes "
              "from first (share of the group), and the worst preset's emission–absorption PSNR of that image against the oracle.", "",
              "| dataset | run | ε | store kB/view | kB/group | MM | LS | RLS | LS bits/knot | knots/hit pixel | worst EA PSNR (TF) | ct_bone PSNR | MIP p99 /255 | first stage kB (share) | its worst EA PSNR (TF) | build (s) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in q["rows"]:
            b = r["bytes"]
            worst = min(r["psnr_db"], key=r["psnr_db"].get)
            first = first_psnr = "—"
            if r.get("base_psnr_db"):
                fs = b.get("mm", 0) + b.get("base", 0)
                bw = min(r["base_psnr_db"], key=r["base_psnr_db"].get)
                first = f"{fs / 1e3:.0f} ({fs / r['total_bytes']:.0%})"
                first_psnr = f"{r['base_psnr_db'][bw]:.1f} ({bw})"
            eps = f"{r['epsilon']:.4g}" + (f"–{r['epsilon_max']:.4g}" if r.get("epsilon_max", r["epsilon"]) > r["epsilon"] else "")
            L.append(f"| {r['dataset']} | {r['run']} | {eps} | {r.get('store_bytes_per_view', r['total_bytes']) / 1e3:.0f} | "
                     f"{r['total_bytes'] / 1e3:.0f} | {b.get('mm', 0) / 1e3:.0f} | "
                     f"{b.get('ls', 0) / 1e3:.0f} | {b.get('rls', 0) / 1e3:.0f} | {r['ls_bits_per_knot']:.2f} | {r['knots_per_hit_pixel']:.1f} | "
                     f"{r['psnr_db'][worst]:.1f} ({worst}) | {r['psnr_db']['ct_bone']:.1f} | {r['mip_p99_255']:.2f} | {first} | {first_psnr} | {r['build_s']:.1f} |")
        L += ["", "The volumes against one view (the `45 dB, every preset` row): raw, zstd-3, and SZ3 at an absolute error of 1 % of the value "
              "range (hdf5plugin, 64³ chunks), what a user would ship to a client-side ray caster instead. A view's bytes grow about linearly with "
              "the rays' length and a volume's with its cube, so one view is smaller than the volume's zstd (SZ3) from an edge about "
              "n·√(view / volume) on.", "",
              "| dataset | dims | dtype | raw MB | zstd MB | SZ3 MB | view MB | view / zstd | view / SZ3 | edge where a view < zstd | < SZ3 |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for v in q["volumes"]:
            r = next(x for x in q["rows"] if x["dataset"] == v["dataset"] and x["run"].startswith("45 dB, every"))
            n0 = max(v["dims"])
            view = r["total_bytes"]
            L.append(f"| {v['dataset']} | {'×'.join(map(str, v['dims']))} | {v['dtype']} | {v['raw'] / 1e6:.2f} | {v['zstd'] / 1e6:.2f} | "
                     f"{v['sz3'] / 1e6:.2f} | {view / 1e6:.2f} | {view / v['zstd']:.2f} | {view / v['sz3']:.2f} | "
                     f"{n0 * math.sqrt(max(1.0, view / v['zstd'])):.0f} | {n0 * math.sqrt(max(1.0, view / v['sz3'])):.0f} |")
        L.append("")
    if res.get("coding"):
        c = res["coding"]
        L += [f"## Knot coding: bits per LS knot of other codings ({c[0]['image_px']}², the default store's first four level-0 views)", "",
              "Each view's spline as one list per pixel. `one list`: zstd-1 of its 16-bit per-pixel depth deltas and scalar codes, per "
              "131,072-knot chunk, as format 3 stored it; `byte depths`: the depth deltas a byte each, those of 255 or more stored whole "
              "beside (format 5's coding, docs/store-format.md). The dictionary "
              "(zstd, 110 kB) is trained on views 1–3 and applied to view 0 (`plain`: view 0 without it). Scalar prediction: a knot's "
              "code minus the left neighbour's spline at its depth (view 0), as order-0 entropy and zstd-1. RLS: bits per LS knot of "
              "format 1's stored RLS-PRI, of a 1-bit mask over the LS segments, and of format 2, which derives it (0).", "",
              "| dataset | ε | one list | byte depths | zstd-3 | zstd-19 | shuffled depths | dictionary (plain) | scalars zstd | scalars entropy | left-residual entropy | left-residual zstd | RLS stored | RLS mask |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in c:
            L.append(f"| {r['dataset']} | {r['epsilon']:.4g} | {r['store_zstd1']:.2f} | {r.get('byte_t_zstd1', math.nan):.2f} | {r['zstd3']:.2f} | {r['zstd19']:.2f} | {r['shuffle_t_zstd1']:.2f} | "
                     f"{r['dictionary_view0']:.2f} ({r['plain_view0']:.2f}) | {r['s_zstd1']:.2f} | {r['s_entropy']:.2f} | {r['s_left_residual_entropy']:.2f} | "
                     f"{r['s_left_residual_zstd1']:.2f} | {r['rls_stored_per_ls_knot']:.2f} | {r['rls_mask_per_ls_knot']:.2f} |")
        L.append("")
    if res.get("fidelity"):
        L += ["## MIP fidelity (MM-PRI, 8-bit scalars, default step) vs the oracle (step 0.02 voxel, float64)", "",
              "The default MM-PRI holds each ray's knots' min and max, with the knots at the true peaks (on by default); `exact MM` holds the trilinear field's "
              "exact extrema along each ray (`build --exact-mm`).", "",
              "| dataset | view | px | grey ramp p99 /255 | grey ramp max /255 | ct_bone p99 /255 | ct_bone max /255 | exact MM grey ramp p99 /255 | exact MM grey ramp max /255 "
              "| exact MM ct_bone p99 /255 | exact MM ct_bone max /255 |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        nan = float("nan")
        for r in res["fidelity"]:
            L.append(f"| {r['dataset']} | {r['view']} | {r['image_px']} | {r['mip_grey_ramp_p99_255']:.2f} | {r['mip_grey_ramp_max_255']:.2f} | "
                     f"{r['mip_ct_bone_p99_255']:.2f} | {r['mip_ct_bone_max_255']:.2f} | {r.get('exact_mip_grey_ramp_p99_255', nan):.2f} | "
                     f"{r.get('exact_mip_grey_ramp_max_255', nan):.2f} | {r.get('exact_mip_ct_bone_p99_255', nan):.2f} | {r.get('exact_mip_ct_bone_max_255', nan):.2f} |")
        L.append("")
    if res.get("tables"):
        L += ["## Range-max table costs (seed Table 1, measured; `cargo run --release --example table_costs`)", "",
              "Query: 200,000 random intervals, mean ns per query (end-point interpolation included). Update: a centred sub-range edit of 1 %, 10 %, 100 % of the entries, in place. "
              "`spline` is the T_lin search over a TF of n knots.", "",
              "| table | n | entries | bytes | build (ms) | query (ns) | update 1 % (µs) | update 10 % (µs) | update 100 % (µs) |", "|---|---|---|---|---|---|---|---|---|"]
        for r in res["tables"]:
            if r.get("refused"):
                L.append(f"| {r['kind']} | {r['n']} | {r['entries']:,} | refused (over the 2^28-entry limit) | | | | | |")
            else:
                L.append(f"| {r['kind']} | {r['n']} | {r['entries']:,} | {r['bytes']:,} | {r['build_s'] * 1e3:.3f} | {r['query_ns']:.1f} | "
                         f"{r['update_1pct_s'] * 1e6:.1f} | {r['update_10pct_s'] * 1e6:.1f} | {r['update_100pct_s'] * 1e6:.1f} |")
        L.append("")
    if res.get("tfedit"):
        L += ["## TF edit → new image (CPU reference, one view per store) vs VTK re-rendering after the same edit", "",
              "Stores: lidc_chest_ct and embryo (8-bit), headsq_ct (int16), embryo ×257 and viscous_fingers (float32), the last three as 16-bit stores hold them; one level-0 view each, at the ε the default build chooses (its 45 dB quality target; column ε), the RLS-PRI derived as format 2 does, TF `ct_bone` (`hot` on viscous_fingers). "
              "Ours: compile the edited TF (table, range-max table), build the mode's tables and render from the PRI arrays in memory into the image already held, through the Python binding: "
              "8-bit premultiplied RGBA as a viewer displays it (the speed-up), and float32 RGBA. MM modes read one level-pair table entry per pixel; spline modes read each knot's level as a byte and each pixel's level range (these indexes are made once per view and do not depend on the TF; a 16-bit store's on 256 levels, docs/render-modes.md). Each time is the best of `--tfedit-repeats` edits (10 by default, 50 for the MM modes) in each of `--tfedit-rounds` rounds (3 by default), VTK's too: a round runs VTK's edits, then ours, so that both sides sample the machine's speed as it drifts. "
              "VTK: `vtkFixedPointVolumeRayCastMapper` re-render into its 8-bit window after setting the edited TF (MIP blend for mip/mop/minip, composite for the others), at the product's 0.5-voxel step.", "",
              "| store | bits | ε | px | knots | mode | ours 8-bit (ms) | ours float32 (ms) | VTK (ms) | speed-up | speed-up float32 |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        nan = float("nan")
        for r in res["tfedit"]:
            L.append(f"| {r.get('dataset', 'lidc_chest_ct')} | {r.get('scalar_bits', 8)} | {r.get('epsilon', 0.005):.4g} | {r['image_px']} | {r.get('knots', 0) / 1e6:.1f} M | {r['mode']} | {r['ours_s'] * 1e3:.2f} | {r.get('ours_f32_s', nan) * 1e3:.2f} | {r.get('vtk_s', nan) * 1e3:.0f} | "
                     f"{r.get('speedup', nan):.1f}× | {r.get('speedup_f32', nan):.1f}× |")
        L.append("")
    if res.get("preint"):
        L += ["## Emission–absorption representations after a TF edit", "",
              "emission_absorption on one level-0 view per tfedit store at 512² (8-bit, 16-bit and float stores as they hold their views, ε = 0.005, TF `ct_bone`, `hot` on viscous_fingers), "
              "by each representation of the pre-integration: the level-pair table on 256 levels (the default fast path; scalars on their nearest of 256 levels), "
              "the 2D pre-integration table read bilinearly on the stored scalars (`exact_scalars=True`, `preint_px` 256 or 1024), the Riemann sum, and the exact integral of the stored splines, "
              "the reference for the error columns (float32 RGBA, in /255). Time: compile the edited TF, build the tables and render, through the Python binding, best of `--repeats`.", "",
              "| store | bits | representation | TF edit (ms) | max error (/255) | p99 error (/255) |", "|---|---|---|---|---|---|"]
        for r in res["preint"]:
            L.append(f"| {r['dataset']} | {r['scalar_bits']} | {r['representation']} | {r['edit_s'] * 1e3:.1f} | {r['max_255']:.2f} | {r['p99_255']:.2f} |")
        L.append("")
    if res.get("preint_fidelity"):
        pf = res["preint_fidelity"]
        tfs = list(dict.fromkeys(r["tf"] for r in pf))
        L += [f"## Pre-integration against the exact integral, every volume ({pf[0]['image_px']}², default build)", "",
              "emission_absorption's worst pixel against the oracle (step 0.05 voxel, float64) over views 0, 1, 4, 5 and 8 of a level-0 store built "
              "with the defaults (the quality target chooses ε), by the default pre-integration and by the exact integral of the same stored splines: "
              "`preintegrated / exact` max error in /255 and their ratio (goal ≤ 1.5). Long segments that are not thin are composited in pieces "
              "(emission_absorption.rs `pieces`); before that, mni_icbm152_t1 under ct_bone measured 4.72 / 2.39 = 1.97 and under ct_vessels "
              "12.53 / 9.76 = 1.28 (the same run otherwise).", "",
              "| volume | ε | " + " | ".join(tfs) + " |", "|---|---|" + "---|" * len(tfs)]
        for f in dict.fromkeys(r["file"] for r in pf):
            rs = {r["tf"]: r for r in pf if r["file"] == f}
            L.append(f"| {f.rsplit('_', 2)[0]} | {next(iter(rs.values()))['epsilon']:.4f} | "
                     + " | ".join(f"{rs[t]['preint_max_255']:.2f} / {rs[t]['exact_max_255']:.2f} = **{rs[t]['ratio']:.2f}**" for t in tfs) + " |")
        L += ["", f"Worst ratio: {max(r['ratio'] for r in pf):.2f}.", ""]
    if res.get("decode"):
        dec = res["decode"]
        L += ["## A new view: decode and off-sample frames", "",
              "Decode: a stored view's bytes on disk (zstd shards) to a renderable `ViewSample` (`View.sample()` on a freshly opened store: the "
              "synchronous shard reader, the knots decoded from their codes in the core, the view's level indexes), level-0 views 0, 4 and 8 of stores built "
              "with the defaults, best of `--repeats`; a warm-up decode first (a process's very first decode also grows its heap). Frames: `pixelray.render_view` "
              "on a lidc_chest_ct store (level 0, 512²), view 3 turned by 3° (the first frame: decode, slabs, warp) then 4°, 5°, 6° with the same TF (the "
              "kept slabs warped), 32 slabs, the nearest sample; VTK renders the 5° camera from the volume (composite for lsi, MIP for mm_slabs).", "",
              "| store | bits | px | view | MB stored | knots | decode (ms) | MB/s |", "|---|---|---|---|---|---|---|---|"]
        for r in dec["decode"]:
            L.append(f"| {r['dataset']} | {r['scalar_bits']} | {r['image_px']} | {r['view']} | {r['bytes'] / 1e6:.1f} | {r['knots'] / 1e6:.2f} M | "
                     f"{r['decode_s'] * 1e3:.0f} | {r['bytes'] / 1e6 / r['decode_s']:.0f} |")
        L += ["", "| method | mode | px | slabs | first frame (ms) | kept slabs (ms, best / median) | slab memory (MB) | VTK (ms) |", "|---|---|---|---|---|---|---|---|"]
        nan = float("nan")
        for r in dec["frames"]:
            L.append(f"| {r['method']} | {r['mode']} | {r['image_px']} | {r['slabs']} | {r['first_frame_s'] * 1e3:.0f} | "
                     f"{r['kept_slabs_s'] * 1e3:.0f} / {r['kept_median_s'] * 1e3:.0f} | {r['slab_bytes'] / 1e6:.0f} | {r.get('vtk_s', nan) * 1e3:.0f} |")
        L.append("")
    if res.get("modes"):
        L += ["## Fidelity of every mode vs the oracle (ε = 0.005, default 0.5-voxel step, ct_bone; oracle step 0.02 voxel, float64)", "",
              "Errors over the pixels either image covers, all four channels; lmip threshold 0.3 and prominence 0.02 (`lmip (0.0)`: prominence 0, the seed's literal rule, in both), depth ramp 1 → 0.2.", "",
              "| dataset | px | mode | p99 (/255) | max (/255) | PSNR (dB) |", "|---|---|---|---|---|---|"]
        for r in res["modes"]:
            L.append(f"| {r['dataset']} | {r['image_px']} | {r['mode']} | {r['p99_255']:.2f} | {r['max_255']:.1f} | {r['psnr_db']:.1f} |")
        L.append("")
    if res.get("offsample"):
        import offsample

        L += offsample.summary(res)
    if res.get("warp_px"):
        import offsample

        wp = res["warp_px"]
        rows = list(wp["rows"])
        o = res.get("offsample")
        if o and o.get("angle"):
            rows += [{**r, "image_px": o["image_px"]} for r in o["angle"] if "image_px" not in r]
        sizes = sorted({r["image_px"] for r in rows})
        fr = offsample.FRACTIONS
        L += ["## Warps at other image sizes (error against the angle to the nearest sample)", "",
              f"As in the section above (level-3 sample 37, rotated by a fraction of the level-3 spacing, {wp['spacing_deg']:.2f}°; oracle step "
              f"{wp['oracle_step']} voxel), at {', '.join(f'{n}²' for n in sizes)}, for the client's warp (32 slabs, the nearest sample) and a sample "
              "cast at the camera itself (`on_sample`, the resolution's own floor). Mean of the two rotations. The 512² rows are the section "
              "above's run.", ""]
        for ds in sorted({r["dataset"] for r in rows}):
            for method, mode, key, unit in (("lsi", "emission_absorption", "psnr_db", "PSNR dB"), ("mm_slabs", "mip", "p99_255", "p99 /255")):
                L += [f"**{ds}, {method} ({mode}), {unit}**", "",
                      "| px | rows | " + " | ".join(f"{f:g}× ({f * wp['spacing_deg']:.1f}°)" for f in fr) + " |", "|---|---|" + "---|" * len(fr)]
                for n in sizes:
                    for label, meth, k, b in ((method, method, 32, 1), ("on_sample", "on_sample", 0, 0)):
                        vals = []
                        for f in fr:
                            sel = [r[key] for r in rows if r["dataset"] == ds and r["image_px"] == n and r["method"] == meth and r["mode"] == mode
                                   and r["slabs"] == k and r["blend"] == b and r["fraction"] == f]
                            vals.append(f"{np.mean(sel):.2f}" if sel else "")
                        L.append(f"| {n} | {label} | " + " | ".join(vals) + " |")
                L.append("")
    if res.get("web"):
        w = res["web"]
        L += ["## The browser client (headless Chromium 156, SwiftShader; lidc_chest_ct, 512², level 0)", "",
              "Time from navigation start to the first image on the canvas (the best and the median of 5 first visits: each page load in a browser context of its own, so nothing is cached, "
              "the workers' fetches included) and the bytes it needs: "
              "the store data the client fetched (its own count: manifests, shard indexes, chunks) and the client itself (page, app and worker scripts, "
              "the zstd decoder); through `pixelray serve --throttle 50,40` (one 50 Mbit/s pipe shared by all connections, 40 ms before each response).", "",
              "The store is a default build (ε " + (f"{w['epsilon']:.4g}" if "epsilon" in w else "0.005") + "); `mip` needs the MM-PRI only, `emission_absorption` "
              "the MM- and LS-PRI of the view. The worker hands a view's MM-PRI over as soon as it is decoded, so a spline mode first shows the view's MIP, "
              "then the LS-PRI's base layer (store format 4 on), then the whole; "
              "`mode's own`: the first image of emission_absorption itself (from the base layer), `whole`: from the view's whole splines, and the store data the "
              "page had when it drew each (the neighbours' prefetches start once the view's whole data is in).", "",
              "| link | mode | first image (ms), best / median | runs (ms) | store data | mode's own (ms), best / median | store data by then | whole (ms), best / median | store data by then | client |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for key, label, mode in (("loopback", "loopback", "mip"), ("throttled", "50 Mbit/s, 40 ms", "mip"),
                                 ("loopback_ea", "loopback", "emission_absorption"), ("throttled_ea", "50 Mbit/s, 40 ms", "emission_absorption")):
            if key not in w:
                continue
            runs = w[key]
            times = ", ".join(f"{r['first_image_ms']:.0f}" for r in runs)
            first = [r["first_image_ms"] for r in runs]
            own = [r.get("first_mode_image_ms", r["first_image_ms"]) for r in runs]
            by_own = runs[0].get("data_bytes_at_mode_image", runs[0]["data_bytes_at_first_image"])
            full = [r.get("full_mode_image_ms", r.get("first_mode_image_ms", r["first_image_ms"])) for r in runs]
            by_full = runs[0].get("data_bytes_at_full_mode_image", by_own)
            L.append(f"| {label} | {mode} | {_best_median(first)} | {times} | {runs[0]['data_bytes_at_first_image'] / 1e3:.0f} kB | "
                     f"{_best_median(own)} | {by_own / 1e3:.0f} kB | {_best_median(full)} | {by_full / 1e3:.0f} kB | {w['static_bytes'] / 1e3:.0f} kB |")
        if w.get("wire"):
            L += ["", "Each mode through the simulated link (50 Mbit/s, 40 ms), first visits (a browser context of its own each; each time the median of 3 visits), "
                  "the default build at 512² and at 1024²: the first image (a spline mode's is the MIP from the MM-PRI), the mode's first image "
                  "(a spline mode's from the LS-PRI's base layer), and its image from the view's whole data, each with the store data fetched by then.", "",
                  "`format 3` is the 512² store written as format 3 (one list per pixel, no base layer), the reference in the same run.", "",
                  "| px | store | mode | first image (ms) | mode's first (ms) | store data by then | whole (ms) | store data by then |", "|---|---|---|---|---|---|---|---|"]
            for r in w["wire"]:
                fmt = "format 3" if r["store"].endswith("_f3") else "layered"
                L.append(f"| {r['image_px']} | {fmt} | {r['mode']} | {r['first_ms']:.0f} | {r['mode_ms']:.0f} | {r['mode_bytes'] / 1e3:.0f} kB | "
                         f"{r['full_ms']:.0f} | {r['full_bytes'] / 1e3:.0f} kB |")
        L += ["", f"Frame time per mode at {w['image_px']}² (best of 3, tables built, until one pixel reads back), next to the CPU reference rendering the same view "
              "(`ViewSample.render`, 2 cores, TF tables included):", "",
              "| mode | SwiftShader (ms) | CPU reference (ms) | ratio |", "|---|---|---|---|"]
        for mode, ms in w["frames"].items():
            c = w["cpu_ms"][mode]
            L.append(f"| {mode} | {ms:.1f} | {c:.1f} | {ms / c:.2f} |")
        b = w.get("between")
        if b:
            L += ["", f"Views between the samples in the client (SwiftShader, {w['image_px']}², the client's WARP: 32 slabs, nearest sample): recomputing the shown sample's layered slab images "
                  f"after a TF edit {b['lsi_recompute_ms']:.0f} ms; frames on the sample against frames 1.8° off it (the method the page used):", "",
                  "| mode | on the sample (ms) | between samples (ms) | method |", "|---|---|---|---|"]
            for mode in ("emission_absorption", "mop"):
                L.append(f"| {mode} | {b[mode]['on_sample_ms']:.1f} | {b[mode]['between_ms']:.1f} | {b[mode]['method']} |")
        if w.get("decode"):
            L += ["", "A new view in the worker (512², level 0, views 0, 4 and 8, loopback, best of 3 after a warm-up): from the request to the decoded "
                  "view (MM-PRI and LS-PRI knots, as the renderers take them) and to the last file's arrival; the zstd frames decode on the worker's "
                  "pool (one decoder per core, zstddec's WebAssembly libzstd), the knots in the fetch worker:", "",
                  "| store | bits | view | MB fetched | knots | to the last byte (ms) | decoded (ms) | after the last byte (ms) |", "|---|---|---|---|---|---|---|---|"]
            for d in w["decode"]:
                bits = 16 if d["store"].endswith("_u16") else 8
                if d["store"].endswith("_f3"):
                    d = {**d, "store": d["store"][:-3] + " (format 3)"}
                L.append(f"| {d['store']} | {bits} | {d['view']} | {d['bytes'] / 1e6:.1f} | {d['knots'] / 1e6:.2f} M | {d['fetch_ms']:.0f} | "
                         f"{d['reply_ms']:.0f} | {d['reply_ms'] - d['fetch_ms']:.0f} |")
        vb = w["view_bytes"]
        L += ["", f"GPU bytes per cached view ({vb.get('knots', 0):,} LS knots): MM-PRI texture {vb['mm']:,}; compact 2D knot texture + index "
              f"{vb.get('compact', 0):,}; tiled 2D texture stack (16² tiles, empty tiles removed) + index {vb.get('tiled', 0):,}.", ""]
    if res.get("serve"):
        sv = res["serve"]
        L += ["## Serving under load (`pixelray serve`, loopback)", "",
              f"{sv['runs'][0]['clients']} concurrent clients, each one keep-alive connection fetching the {sv['files']} files "
              f"({sv['bytes'] / 1e6:.1f} MB) of a lidc_chest_ct store (level 1, 256²) in random order for {sv['runs'][0]['seconds']:.0f} s "
              "(bench/serve_load.py, asyncio in another process on the same 2 cores); RSS of the server's processes sampled every 0.5 s.", "",
              "| server processes | requests/s | p50 (ms) | p99 (ms) | max (ms) | errors | RSS start → max → end (MiB) |", "|---|---|---|---|---|---|---|"]
        for r in sv["runs"]:
            L.append(f"| {r['workers']} | {r['rps']:.0f} | {r['p50_ms']:.1f} | {r['p99_ms']:.1f} | {r['max_ms']:.0f} | {r['errors']} | "
                     f"{r['rss_start_mib']:.0f} → {r['rss_max_mib']:.0f} → {r['rss_end_mib']:.0f} |")
        L.append("")
    if res.get("fuzz"):
        L += ["## Fuzzing (bench/run.py `fuzz`: the test suite's families with more cases, seed 20261224)", "",
              "Readers: byte mutations (flips, cuts, inserts, deletions) of the seeds in testdata/fuzz/valid/, opened and read whole, plus "
              "testdata/fuzz/bad/; TF and depth JSON: generated documents; store: a mutated file of a view, rendered (a valid result "
              "is the undamaged image, any other image a failure); HTTP: random paths, methods, Range and Host headers and bodies "
              "(a failure is an exception or a 5xx).", "",
              "| family | cases | clear errors | valid results | failures |", "|---|---|---|---|---|"]
        for k, t in res["fuzz"].items():
            L.append(f"| {k} | {t['cases']} | {t['errors']} | {t['valid']} | {t['failures']} |")
        L.append("")
    if res.get("drag"):
        dg = res["drag"]
        L += ["## Input to frame while dragging (the browser client, SwiftShader)", "",
              f"bench/drag_bench.mjs on a lidc_chest_ct store (level 0, {dg['image_px']}², default build, with its orthogonal LS-PRIs) at 1280×800: "
              "real pointer moves over the view, one per animation frame (short drags from a sample stay within the warp's 4.5°; long ones "
              "go past it to the orthogonal LS-PRIs), and moves of a TF point over the sample itself. Latency: from the oldest move not yet "
              "drawn to the frame drawn (the page's clock, GPU work waited for). Off the samples the page draws at the scale that keeps a "
              "frame near 40 ms and refines the resting camera at full resolution in bands; `full frame`: that camera's frame at full "
              "resolution, once the drag rests.", "",
              "| mode | frames from | frames | p50 (ms) | p95 (ms) | max (ms) | scales drawn | full frame (ms) |", "|---|---|---|---|---|---|---|---|"]
        for r in dg["rows"]:
            full = "" if r["full_ms"] is None else f"{r['full_ms']:.0f}"
            L.append(f"| {r['mode']} | {r['method']} | {r['frames']} | {r['p50_ms']:.0f} | {r['p95_ms']:.0f} | {r['max_ms']:.0f} | "
                     f"{', '.join(str(x) for x in r['scales'])} | {full} |")
        L.append("")
    text = "\n".join(L)
    if kept:
        head = text.split("\n## ", 1)[0].rstrip("\n") + "\n"
        fresh, _ = md_sections(text)
        text = "\n".join([head] + [fresh.get(k) or kept[k] for k, _ in SECTIONS if k in fresh or k in kept])
    (ROOT / "bench" / "RESULTS.md").write_text(text)


def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def bench_drag(args):
    """Input-to-frame latency during drags in SwiftShader (bench/drag_bench.mjs) on a lidc_chest_ct
    store as a default build makes it, with its orthogonal LS-PRIs (level 0, 512²)."""
    from pixelray.server.app import Served

    d = Path(tempfile.mkdtemp(prefix="pixelray-drag-"))
    try:
        f, spacing, _ = DATASETS["lidc_chest_ct"]
        pixelray.build(pixelray.open_volume(DATA / f, spacing=spacing), out=d / "stores" / "lidc", level=0, image_px=512, ortho3=True, progress=False)
        out = d / "drag.json"
        with Served(d / "stores") as url:
            subprocess.run(["node", str(ROOT / "bench" / "drag_bench.mjs"), "--url", url, "--store", "lidc", "--out", str(out)],
                           check=True, capture_output=True, text=True, timeout=3000)
        res = json.loads(out.read_text())
        rows = {}
        for dr in res["drags"]:
            for fr in dr["frames"]:
                key = (dr["mode"], fr["method"])
                r = rows.setdefault(key, {"ms": [], "scales": [], "full_ms": []})
                r["ms"].append(fr["ms"])
                r["scales"].append(fr["scale"])
            rows.setdefault((dr["mode"], dr["full"]["method"]), {"ms": [], "scales": [], "full_ms": []})["full_ms"].append(dr["full"]["ms"])
        table = []
        for (mode, method), r in rows.items():
            if not r["ms"]:
                continue
            ms = np.array(r["ms"])
            row = {"mode": mode, "method": method, "frames": len(ms), "p50_ms": float(np.percentile(ms, 50)), "p95_ms": float(np.percentile(ms, 95)),
                   "max_ms": float(ms.max()), "scales": sorted(set(r["scales"])), "full_ms": min(r["full_ms"]) if r["full_ms"] else None}
            print(f"  drag {mode} {method}: {row['frames']} frames p50 {row['p50_ms']:.0f} ms p95 {row['p95_ms']:.0f} ms max {row['max_ms']:.0f} ms "
                  f"scales {row['scales']} (full frame {row['full_ms']} ms)", flush=True)
            table.append(row)
        return {"image_px": res["image_px"], "rows": table}
    finally:
        shutil.rmtree(d, ignore_errors=True)


def bench_serve(args):
    """200 concurrent clients on loopback fetching a lidc_chest_ct store's files for 30 s
    (bench/serve_load.py): requests/s, latency, errors and the server's RSS through the run,
    for each way `pixelray serve` can run (one process; `--workers` processes)."""
    from pixelray.server.app import Served

    d = Path(tempfile.mkdtemp(prefix="pixelray-serve-"))
    try:
        f, spacing, _ = DATASETS["lidc_chest_ct"]
        store = Path(pixelray.build(pixelray.open_volume(DATA / f, spacing=spacing), out=d / "lidc.pri", level=1, image_px=256, progress=False))
        files = sorted(f for f in (store / "views").rglob("*") if f.is_file() and not any(p.startswith(".") for p in f.relative_to(store).parts))
        listing = d / "paths.json"
        listing.write_text(json.dumps([[f"/stores/lidc.pri/{f.relative_to(store).as_posix()}", f.stat().st_size] for f in files]))
        out = {"files": len(files), "bytes": sum(f.stat().st_size for f in files), "runs": []}
        for workers in args.serve_workers:
            extra = () if workers == 1 else ("--workers", str(workers))
            sv = Served(d, *extra)
            with sv as url:
                port = int(url.rsplit(":", 1)[1].strip("/"))
                rss = [sum(_rss_kib(p) for p in _served_pids(sv))]
                done = threading.Event()

                def sample():
                    while not done.wait(0.5):
                        rss.append(sum(_rss_kib(p) for p in _served_pids(sv)))
                t = threading.Thread(target=sample, daemon=True)
                t.start()
                r = subprocess.run([sys.executable, str(ROOT / "bench" / "serve_load.py"), "127.0.0.1", str(port), str(args.serve_clients),
                                    str(args.serve_seconds), str(listing)], capture_output=True, text=True, check=True)
                done.set()
                t.join()
                run = json.loads(r.stdout)
                run.update(workers=workers, rss_start_mib=rss[0] / 1024, rss_max_mib=max(rss) / 1024, rss_end_mib=rss[-1] / 1024)
                print(f"  serve workers={workers}: {run['rps']:.0f} req/s p50 {run['p50_ms']:.1f} ms p99 {run['p99_ms']:.1f} ms (steady {run['steady_p99_ms']:.1f}, max {run['max_ms']:.0f}) errors {run['errors']} "
                      f"RSS {run['rss_start_mib']:.0f}->{run['rss_max_mib']:.0f} MiB", flush=True)
                out["runs"].append(run)
        return out
    finally:
        shutil.rmtree(d, ignore_errors=True)


def bench_fuzz(args):
    """Fuzz totals per family (the test suite's families, more cases, a fixed seed): cases,
    clear errors (one sentence), valid results, failures (anything else: another exception, a
    wrong image, a 5xx that is not a damaged store's)."""
    sys.path.insert(0, str(ROOT / "testdata" / "fuzz"))
    from mutate import mutate
    from starlette.testclient import TestClient

    from pixelray.depth import DepthFunction
    from pixelray.errors import PixelrayError
    from pixelray.server import create_app
    from pixelray.volume_io.base import Box

    rng = np.random.default_rng(20261224)
    fuzz = ROOT / "testdata" / "fuzz"
    n = args.fuzz_cases
    out = {}

    def cuts():
        return [(int(rng.integers(4)), int(rng.integers(1 << 20)), int(rng.integers(256))) for _ in range(int(rng.integers(1, 5)))]

    def tally(name, cases):
        t = {"cases": 0, "errors": 0, "valid": 0, "failures": 0, "failed": []}
        for what, case in cases:
            t["cases"] += 1
            try:
                r = case()
                t["valid" if r is not False else "failures"] += 1
                if r is False:
                    t["failed"].append(what)
            except PixelrayError as e:
                if "\n" in str(e):
                    t["failures"] += 1
                    t["failed"].append(f"{what}: a message of several lines")
                else:
                    t["errors"] += 1
            except Exception as e:  # noqa: BLE001 - what the fuzzing looks for
                t["failures"] += 1
                t["failed"].append(f"{what}: {type(e).__name__}: {e}"[:200])
        t["failed"] = t["failed"][:10]
        out[name] = t
        print(f"  fuzz {name}: {t['cases']} cases, {t['errors']} errors, {t['valid']} valid, {t['failures']} failures", flush=True)

    d = Path(tempfile.mkdtemp(prefix="pixelray-fuzz-"))
    try:
        def reader_case(seed):
            def case():
                p = d / seed.name
                p.write_bytes(mutate(seed.read_bytes(), cuts()))
                v = pixelray.open_volume(p)
                v.read(Box(0, v.shape[0], 0, v.shape[1], 0, v.shape[2]))
                v.value_range
            return case
        seeds = sorted((fuzz / "valid").iterdir())
        tally("readers", [(s.name, reader_case(s)) for s in seeds for _ in range(n // len(seeds))]
              + [(s.name, lambda s=s: pixelray.open_volume(s)) for s in sorted((fuzz / "bad").iterdir()) if s.suffix != ".json"])

        def json_value(depth=0):
            """A random JSON value (nested at most 3 deep; huge and non-finite numbers included)."""
            k = int(rng.integers(8 if depth < 3 else 5))
            if k == 0:
                return None
            if k == 1:
                return bool(rng.integers(2))
            if k == 2:
                return int(rng.integers(-2**62, 2**62)) * int(rng.choice([1, 10**30]))
            if k == 3:
                return float(rng.normal()) * 10.0 ** int(rng.integers(-5, 300))
            if k == 4:
                return "".join(chr(int(c)) for c in rng.integers(32, 0x3000, int(rng.integers(6))))
            if k == 5:
                return [json_value(depth + 1) for _ in range(int(rng.integers(6)))]
            if k == 6:
                return {str(rng.choice(["points", "table", "density_scale", "table_size", "tie", "kind", "density", "x"])): json_value(depth + 1)
                        for _ in range(int(rng.integers(5)))}
            return float("nan")

        def tf_case():
            lo, hi = (-0.2, 1.2) if rng.random() < 0.5 else (0.0, 1.0)
            rows = [[float(v) for v in rng.uniform(lo, hi, 5 if rng.random() < 0.8 else int(rng.integers(3, 7)))] for _ in range(int(rng.integers(0, 6)))]
            if rng.random() < 0.6:
                rows.sort(key=lambda r: r[0])
            spec = json_value() if rng.random() < 0.3 else {"points": rows,
                                                            "density_scale": json_value(2) if rng.random() < 0.5 else float(rng.uniform(-1, 1e7)),
                                                            "table_size": int(rng.integers(-5, 70000)) if rng.random() < 0.8 else json_value(2)}

            def case():
                TransferFunction.load(spec if isinstance(spec, dict) else {"points": spec})
            return case

        def depth_case():
            num = (lambda: json_value(2)) if rng.random() < 0.3 else (lambda: float(rng.uniform(-0.5, 3)))
            spec = json_value() if rng.random() < 0.3 else {
                "kind": str(rng.choice(["ramp", "exponential", "spline", "x"])), "near": num(), "far": num(), "density": num(),
                "points": sorted([[float(rng.uniform(-0.1, 1.1)), num()] for _ in range(int(rng.integers(0, 5)))], key=lambda p: p[0])}

            def case():
                DepthFunction.load(spec if isinstance(spec, dict) else {"kind": spec})
            return case
        tally("tf_json", [("tf", tf_case()) for _ in range(n)])
        tally("depth_json", [("depth", depth_case()) for _ in range(n // 2)])

        src = d / "v.npy"
        np.save(src, (np.arange(12 * 14 * 16).reshape(12, 14, 16) % 97).astype(np.float32))
        store = Path(pixelray.build(src, out=d / "s.pri", level=0, image_px=24, epsilon=0.01, progress=False))
        want = pixelray.render(store, 0, mode="emission_absorption", tf="ct_bone")
        files = sorted(p for p in (store / "views" / "000000").rglob("*") if p.is_file())

        def store_case(i):
            def case():
                copy = d / f"c{i}"
                shutil.copytree(store, copy)
                try:
                    f = copy / files[int(rng.integers(len(files)))].relative_to(store)
                    f.write_bytes(mutate(f.read_bytes(), cuts()))
                    return bool(np.array_equal(pixelray.render(copy, 0, mode="emission_absorption", tf="ct_bone"), want))
                finally:
                    shutil.rmtree(copy, ignore_errors=True)
            return case
        tally("store", [("view 0", store_case(i)) for i in range(n // 2)])

        client = TestClient(create_app(d, allowed_hosts=["testserver"]))
        names = ["views/000000/mm/zarr.json", "zarr.json", "views/000000/ls_t/c/0", ".build.lock", ".source.json", "..", "%2e%2e", "views", ""]

        def http_case():
            path = "/" + "/".join(str(rng.choice(["stores", "api", "datasets", "s.pri", "presets", "views", "%00", "..", "x" * 300, "\u00e9"]))
                                  for _ in range(int(rng.integers(1, 4))))
            if rng.random() < 0.5:
                path = f"/stores/s.pri/{rng.choice(names)}"
            headers = {}
            if rng.random() < 0.5:
                a, b = (int(v) for v in rng.integers(-5, 5000, 2))
                headers["Range"] = str(rng.choice([f"bytes={a}-{b}", f"bytes=-{b}", f"bytes={a}-", "bytes=", "items=0-1", f"bytes={a}-{b},{b}-{a}"]))
            if rng.random() < 0.2:
                headers["Host"] = str(rng.choice(["evil.example", "testserver", "", "a" * 300]))
            method = str(rng.choice(["GET", "GET", "HEAD", "POST", "OPTIONS"]))

            def case():
                r = client.request(method, path, headers=headers, content=bytes(rng.integers(0, 256, int(rng.integers(0, 64)), dtype=np.uint8)))
                return r.status_code < 500
            return case
        tally("http", [("http", http_case()) for _ in range(n)])
    finally:
        shutil.rmtree(d, ignore_errors=True)
    return out


def _served_pids(served) -> list[int]:
    """The `pixelray serve` process and its worker processes."""
    pids = [served.proc.pid]
    try:
        children = Path(f"/proc/{served.proc.pid}/task/{served.proc.pid}/children").read_text().split()
        pids += [int(c) for c in children]
    except OSError:
        pass
    return pids


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--vtk-python", help="Python of the bench environment with VTK (omit to skip the peer)")
    ap.add_argument("--only", choices=("scale", "e2e", "ondemand", "build", "rd", "fidelity", "tables", "tfedit", "preint", "preint_fidelity", "decode", "modes", "offsample", "web", "quality", "coding", "warp_px", "serve", "fuzz", "drag"), action="append")
    ap.add_argument("--off-px", type=int, default=512, help="offsample: image size (the store default)")
    ap.add_argument("--off-oracle-step", type=float, default=0.1, help="offsample: oracle step in voxels")
    ap.add_argument("--warp-px", type=int, nargs="+", default=[256], help="warp_px: image sizes of the error against the angle (offsample has --off-px)")
    ap.add_argument("--modes-px", type=int, default=128)
    ap.add_argument("--scale-sizes", type=int, nargs="+", default=[128, 256, 512], help="scale: volume edges to build (1024 takes a few minutes)")
    ap.add_argument("--ondemand-sizes", type=int, nargs="+", default=[256, 1024], help="ondemand: volume edges (1024 adds the 2-worker level-1 build)")
    ap.add_argument("--views", type=int, default=3, help="views per dataset for the build timing")
    ap.add_argument("--serve-clients", type=int, default=200, help="serve: concurrent clients")
    ap.add_argument("--fuzz-cases", type=int, default=400, help="fuzz: cases per family (half for the store and the depth function)")
    ap.add_argument("--serve-seconds", type=float, default=30, help="serve: seconds of load per run")
    ap.add_argument("--serve-workers", type=int, nargs="+", default=[1, 2], help="serve: server processes of each run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tfedit-repeats", type=int, default=10,
                    help="tfedit: TF edits timed per mode and round, ours and VTK's alike (the minimum of each is reported)")
    ap.add_argument("--tfedit-rounds", type=int, default=3,
                    help="tfedit: rounds of VTK's edits then ours (each side's minimum over all rounds)")
    ap.add_argument("--rd-px", type=int, default=192)
    ap.add_argument("--rd-views", type=int, default=2)
    ap.add_argument("--fid-px", type=int, default=192)
    ap.add_argument("--quality-px", type=int, default=512)
    ap.add_argument("--preint-fid-px", type=int, default=64)
    ap.add_argument("--quality-views", type=int, default=4, help="quality: views per store compared with the oracle (all 12 are counted in bytes)")
    ap.add_argument("--quality-oracle-step", type=float, default=0.1, help="quality: the oracle's step for emission-absorption (0.1 is within 78 dB of 0.02)")
    ap.add_argument("--quality-mip-step", type=float, default=0.02, help="quality: the oracle's step for MIP (its sampled maxima converge slowly)")
    args = ap.parse_args()
    only = set(args.only or ("scale", "e2e", "ondemand", "build", "rd", "quality", "coding", "warp_px", "fidelity", "tables", "tfedit", "preint", "preint_fidelity", "decode", "modes", "offsample", "web", "serve", "fuzz", "drag"))
    RESULTS.mkdir(parents=True, exist_ok=True)
    res = {"machine": machine()}
    prev = RESULTS / "latest.json"
    kept = {}
    if prev.exists() and args.only:
        res.update({k: v for k, v in json.loads(prev.read_text()).items() if k not in ("machine",)})
    if args.only and (ROOT / "bench" / "RESULTS.md").exists():
        # Sections with no raw result here (a fresh clone: the JSON is not committed) stay as
        # the summary has them, with the runs that measured them.
        secs, prov = md_sections((ROOT / "bench" / "RESULTS.md").read_text())
        kept = {k: v for k, v in secs.items() if k not in only and not res.get(k)}
        res.setdefault("provenance", {}).update({k: prov[k] for k in kept if k in prov})
    if "scale" in only:
        res["scale"] = bench_scale(args)
    if "e2e" in only:
        res["e2e"] = bench_e2e(args, args.vtk_python)
    if "ondemand" in only:
        res["ondemand"] = bench_ondemand(args)
    if "build" in only:
        res["build"] = bench_build(args, args.vtk_python)
    if "rd" in only:
        res["rd"], res["mm"] = bench_rd(args)
    if "quality" in only:
        res["quality"] = bench_quality(args)
    if "coding" in only:
        res["coding"] = bench_coding(args)
    if "fidelity" in only:
        res["fidelity"] = bench_fidelity(args)
    if "tables" in only:
        res["tables"] = bench_tables(args)
    if "tfedit" in only:
        res["tfedit"] = bench_tfedit(args, args.vtk_python)
    if "preint_fidelity" in only:
        res["preint_fidelity"] = bench_preint_fidelity(args)
    if "preint" in only:
        res["preint"] = bench_preint(args)
    if "decode" in only:
        res["decode"] = bench_decode(args, args.vtk_python)
    if "modes" in only:
        res["modes"] = bench_modes(args)
    if "offsample" in only:
        res["offsample"] = bench_offsample(args)
    if "warp_px" in only:
        res["warp_px"] = bench_warp_px(args)
    if "web" in only:
        res["web"] = bench_web(args)
    if "serve" in only:
        res["serve"] = bench_serve(args)
    if "fuzz" in only:
        res["fuzz"] = bench_fuzz(args)
    if "drag" in only:
        res["drag"] = bench_drag(args)
    prov = res.setdefault("provenance", {})
    for k in only:
        prov[k] = f"{res['machine']['commit']}, {res['machine']['date']}, {res['machine']['cpu']}"
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    (RESULTS / f"bench-{stamp}.json").write_text(json.dumps(res, indent=1))
    shutil.copy(RESULTS / f"bench-{stamp}.json", prev)
    write_summary(res, kept)
    if res.get("offsample"):
        import offsample

        offsample.plot(res, RESULTS / f"offsample-{stamp}.png")
    print(f"wrote {RESULTS / f'bench-{stamp}.json'} and bench/RESULTS.md")


if __name__ == "__main__":
    main()
