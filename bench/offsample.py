"""Views between the samples (`bench/run.py --only offsample`): error against the angle to the
nearest sample for warped layered slab images (emission_absorption) and warped MM slabs (MIP),
for k ∈ {4, 8, 16, 32} slabs and 1–3 blended samples; ortho3 (axis- and view-aligned slices)
at arbitrary views with its stored bytes; the time to recompute one sample's LSIs after a TF
edit. Ground truth: the oracle on the original volume at the target camera."""

from __future__ import annotations

import time
import zlib

import numpy as np

from pixelray import _core
from pixelray.offsample import blend_weights, shown

SLABS = (4, 8, 16, 32)
FRACTIONS = (0.0, 0.25, 0.5, 0.75, 1.0)


def _rotate(d, axis, deg):
    d, axis = np.asarray(d, float), np.asarray(axis, float)
    a = np.radians(deg)
    return d * np.cos(a) + np.cross(axis, d) * np.sin(a) + axis * np.dot(axis, d) * (1 - np.cos(a))


def _errors(img, truth, mode):
    """p99 (/255) over covered pixels and PSNR of the displayed image (RGB over the mode's
    background; a MIP's alpha is only coverage)."""
    a, b = shown(img, mode), shown(truth, mode)
    hit = (img[..., 3] > 0) | (truth[..., 3] > 0)
    e = np.abs(a[hit] - b[hit])
    mse = float(np.mean((a - b) ** 2))
    return float(np.percentile(e, 99) * 255), float(10 * np.log10(1 / max(mse, 1e-20)))


class Samples:
    """Level-3 view samples of one volume, cast on demand and kept."""

    def __init__(self, vol, n):
        self.vol, self.n = vol, n
        dirs, levels, spacing = _core.view_sphere("icosahedron", 3)
        self.dirs = np.array([[-float(c) for c in v] for v in dirs])
        self.spacing_deg = float(spacing[3][1]) if isinstance(spacing[3], (list, tuple)) else float(spacing[3])
        self._cache = {}

    def get(self, i):
        if i not in self._cache:
            d = list(self.dirs[i])
            cam = self.vol.camera(d, None, self.n)
            r = _core.cast_view(self.vol, d, list(cam["up"]), image_px=self.n, epsilon=0.005, tile_px=64, rls=False)
            vs = _core.ViewSample(r["mm"], tile_px=64, diameter=2 * cam["radius"], ls_counts=r["ls_counts"], ls_knots=r["ls_knots"])
            self._cache[i] = (vs, d, list(cam["up"]))
        return self._cache[i]

    def nearest(self, d, k):
        d = np.asarray(d) / np.linalg.norm(d)
        ang = np.degrees(np.arccos(np.clip(self.dirs @ d, -1, 1)))
        idx = np.argsort(ang, kind="stable")[:k]
        return [(int(i), float(ang[i])) for i in idx]


def _oracle(data, src, d, up, n, mode, tf, step):
    return _core.oracle_render(data, src.spacing, list(d), list(up), image_px=n, mode=mode, tf_points=list(tf.points),
                               density_scale=tf.density_scale, step_vox=step, tie=tf.tie)


def error_vs_angle(name, src, data, vol, tf, n, oracle_step, base_view=37):
    """Rows of (method, k, blend, fraction of the level-3 spacing, angle, p99, PSNR)."""
    s = Samples(vol, n)
    box = dict(dims=list(vol.dims), spacing=list(vol.spacing))
    d0 = s.dirs[base_view]
    # Two rotation axes perpendicular to the sample direction.
    a1 = np.cross(d0, [0.0, 0.0, 1.0])
    a1 /= np.linalg.norm(a1)
    a2 = np.cross(d0, a1)
    rows = []
    for frac in FRACTIONS:
        for ai, axis in enumerate((a1, a2)):
            if frac == 0.0 and ai == 1:
                continue
            deg = frac * s.spacing_deg
            d = _rotate(d0, axis, deg)
            cam = vol.camera(list(d), None, n)
            up = list(cam["up"])
            truth = {m: _oracle(data, src, d, up, n, m, tf, oracle_step) for m in ("emission_absorption", "mip")}
            for blend in (1, 2, 3):
                near = s.nearest(d, blend)
                w = blend_weights([a for _, a in near])
                srcs = [(s.get(i)[0], s.get(i)[1], s.get(i)[2], wi) for (i, _), wi in zip(near, w) if wi > 0]
                for k in SLABS:
                    for method, mode in (("lsi", "emission_absorption"), ("mm_slabs", "mip")):
                        img = _core.warp_render(srcs, **box, direction=list(d), up=up, image_px=n, method=method, mode=mode, tf=tf.core, slabs=k)
                        p99, ps = _errors(img, truth[mode], mode)
                        rows.append({"dataset": name, "method": method, "mode": mode, "slabs": k, "blend": blend, "fraction": frac,
                                     "angle_deg": deg, "rotation": ai, "p99_255": p99, "psnr_db": ps, "nearest_deg": near[0][1]})
            # What a sample cast exactly at this view would give (the on-sample floor).
            r = _core.cast_view(vol, list(d), up, image_px=n, epsilon=0.005, tile_px=64, rls=False)
            vs = _core.ViewSample(r["mm"], tile_px=64, diameter=2 * cam["radius"], ls_counts=r["ls_counts"], ls_knots=r["ls_knots"])
            for mode in ("emission_absorption", "mip"):
                p99, ps = _errors(vs.render(mode, tf.core), truth[mode], mode)
                rows.append({"dataset": name, "method": "on_sample", "mode": mode, "slabs": 0, "blend": 0, "fraction": frac, "angle_deg": deg,
                             "rotation": ai, "p99_255": p99, "psnr_db": ps, "nearest_deg": 0.0})
            print(f"offsample {name}: {deg:.2f}° rotation {ai} done", flush=True)
    return rows, s.spacing_deg


def ortho3_rows(name, src, data, vol, tf, n, oracle_step, raw_bytes):
    rows = []
    t0 = time.perf_counter()
    o3 = _core.Ortho3.build(vol, simplifier="lokovic_veach", epsilon=0.005)
    build_s = time.perf_counter() - t0
    # Stored bytes: the same quantisation and codec as the store (8-bit scalars, voxel-index
    # depths delta-coded per pixel, zstd level 3).
    from numcodecs import Zstd

    z = Zstd(level=3)
    stored = 0
    for a, (counts, knots) in enumerate(o3.axes()):
        flat = counts.ravel().astype(np.int64)
        idx = np.rint(knots[:, 0] / vol.spacing[a]).astype(np.int64)
        d = np.diff(idx, prepend=0)
        starts = (np.cumsum(flat) - flat)[flat > 0]
        d[starts] = idx[starts]
        s8 = np.rint(np.clip(knots[:, 1], 0, 1) * 255).astype(np.uint8)
        stored += len(z.encode(counts.astype("<u2").tobytes())) + len(z.encode(d.astype("<u2").tobytes())) + len(z.encode(s8.tobytes()))
    vol_zstd = len(z.encode(np.rint(data * 255).astype(np.uint8).tobytes()))
    sizes = {"dataset": name, "knots": int(o3.knot_count), "stored_bytes": stored, "raw_bytes": raw_bytes, "zstd_volume_bytes": vol_zstd,
             "deflate_volume_bytes": len(zlib.compress(np.rint(data * 255).astype(np.uint8).tobytes(), 6)), "build_s": build_s}
    rng = np.random.default_rng(5)
    for i in range(3):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        cam = vol.camera(list(d), None, n)
        up = list(cam["up"])
        for mode in ("emission_absorption", "mip"):
            truth = _oracle(data, src, d, up, n, mode, tf, oracle_step)
            for slicing in ("axis", "view"):
                t0 = time.perf_counter()
                img = o3.render(direction=list(d), up=up, image_px=n, slicing=slicing, mode=mode, tf=tf.core)
                dt = time.perf_counter() - t0
                p99, ps = _errors(img, truth, mode)
                rows.append({"dataset": name, "view": i, "direction": [round(float(c), 3) for c in d], "mode": mode, "slicing": slicing,
                             "p99_255": p99, "psnr_db": ps, "render_s": dt})
                print(f"ortho3 {name} view {i} {mode} {slicing}: p99 {p99:.2f}/255, PSNR {ps:.1f} dB, {dt:.2f} s", flush=True)
    return rows, sizes


def lsi_timing(vol, tf, n, repeats):
    """CPU reference time to recompute one sample's LSIs after a TF edit, per k."""
    s = Samples(vol, n)
    vs, d, up = s.get(37)
    out = []
    for k in SLABS:
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            _core.lsi_images(vs, dims=list(vol.dims), spacing=list(vol.spacing), direction=d, up=up, tf=tf.core, slabs=k)
            best = min(best, time.perf_counter() - t0)
        w0 = time.perf_counter()
        _core.warp_render([(vs, d, up, 1.0)], dims=list(vol.dims), spacing=list(vol.spacing), direction=d, up=up, image_px=n,
                          method="lsi", mode="emission_absorption", tf=tf.core, slabs=k)
        out.append({"image_px": n, "slabs": k, "lsi_s": best, "lsi_plus_warp_s": time.perf_counter() - w0})
    return out


def summary(res) -> list[str]:
    o = res["offsample"]
    L = ["## Views between the samples (error against the angle to the nearest sample)", "",
         f"lidc_chest_ct ({o['image_px']}², ct_bone) and the viscous-fingers simulation (hot), ε = 0.005. A level-3 sample (view 37; level-3 spacing "
         f"{o['spacing_deg']:.2f}°) is rotated about two axes perpendicular to it by a fraction of the spacing; the oracle (step {o['oracle_step']} voxel, float64) "
         "renders the same camera. Errors are those of the displayed image (RGB over the mode's background; a MIP's alpha is only coverage). "
         "`lsi`: warped layered slab images, emission_absorption, PSNR; `mm_slabs`: warped MM slabs, MIP, 99th-percentile error (/255) over covered pixels. Mean of the two rotations; `blend` is the number of nearest samples blended by inverse angle. "
         "`on_sample` is a sample cast exactly at the target camera (what fetching it would give).", ""]
    rows = o["angle"]
    for ds in sorted({r["dataset"] for r in rows}):
        for method, mode, key, unit in (("lsi", "emission_absorption", "psnr_db", "PSNR dB"), ("mm_slabs", "mip", "p99_255", "p99 /255")):
            L += [f"**{ds}, {method} ({mode}), {unit}**", "",
                  "| slabs | blend | " + " | ".join(f"{f:g}× ({f * o['spacing_deg']:.1f}°)" for f in FRACTIONS) + " |",
                  "|---|---|" + "---|" * len(FRACTIONS)]
            for k in SLABS:
                for b in (1, 2, 3):
                    vals = []
                    for f in FRACTIONS:
                        sel = [r[key] for r in rows if r["dataset"] == ds and r["method"] == method and r["slabs"] == k and r["blend"] == b and r["fraction"] == f]
                        vals.append(f"{np.mean(sel):.2f}" if sel else "")
                    L.append(f"| {k} | {b} | " + " | ".join(vals) + " |")
            sel = {f: [r[key] for r in rows if r["dataset"] == ds and r["method"] == "on_sample" and r["mode"] == mode and r["fraction"] == f] for f in FRACTIONS}
            L.append("| on_sample | – | " + " | ".join(f"{np.mean(v):.2f}" if v else "" for v in sel.values()) + " |")
            L.append("")
    L += ["**ortho3 at random views** (three orthogonal LS-PRIs, ε = 0.005, slices every 0.5 voxel)", "",
          "| dataset | view | direction | mode | slicing | p99 (/255) | PSNR (dB) | CPU render (s) |", "|---|---|---|---|---|---|---|---|"]
    for r in o["ortho3"]:
        L.append(f"| {r['dataset']} | {r['view']} | {tuple(r['direction'])} | {r['mode']} | {r['slicing']} | {r['p99_255']:.2f} | {r['psnr_db']:.1f} | {r['render_s']:.2f} |")
    L += ["", "| dataset | knots | ortho3 stored | raw volume (8 bit) | zstd-3 volume | ortho3 / raw | ortho3 / zstd | build (s) |", "|---|---|---|---|---|---|---|---|"]
    for r in o["ortho3_sizes"]:
        L.append(f"| {r['dataset']} | {r['knots']:,} | {r['stored_bytes']:,} | {r['raw_bytes']:,} | {r['zstd_volume_bytes']:,} | "
                 f"{r['stored_bytes'] / r['raw_bytes']:.2f} | {r['stored_bytes'] / r['zstd_volume_bytes']:.2f} | {r['build_s']:.2f} |")
    L += ["", "**Recomputing one sample's LSIs after a TF edit** (CPU reference, lidc_chest_ct, 2 cores; pre-integrated emission_absorption)", "",
          "| px | slabs | LSI (ms) | LSI + warp (ms) |", "|---|---|---|---|"]
    for r in o["lsi_timing"]:
        L.append(f"| {r['image_px']} | {r['slabs']} | {r['lsi_s'] * 1e3:.0f} | {r['lsi_plus_warp_s'] * 1e3:.0f} |")
    L.append("")
    return L


def plot(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    o = res["offsample"]
    rows = o["angle"]
    datasets = sorted({r["dataset"] for r in rows})
    fig, axes = plt.subplots(len(datasets), 2, figsize=(11, 4 * len(datasets)), squeeze=False)
    for di, ds in enumerate(datasets):
        for ci, (method, mode, key, label) in enumerate((("lsi", "emission_absorption", "psnr_db", "PSNR (dB)"), ("mm_slabs", "mip", "p99_255", "p99 error (/255)"))):
            ax = axes[di][ci]
            for k in SLABS:
                xs = [f * o["spacing_deg"] for f in FRACTIONS]
                ys = [np.mean([r[key] for r in rows if r["dataset"] == ds and r["method"] == method and r["slabs"] == k and r["blend"] == 1 and r["fraction"] == f]) for f in FRACTIONS]
                ax.plot(xs, ys, marker="o", label=f"k = {k}")
            ys = [np.mean([r[key] for r in rows if r["dataset"] == ds and r["method"] == "on_sample" and r["mode"] == mode and r["fraction"] == f]) for f in FRACTIONS]
            ax.plot(xs, ys, "k--", label="on sample")
            ax.axvline(0.5 * o["spacing_deg"], color="grey", lw=0.5)
            ax.set_title(f"{ds}: {method} ({mode})")
            ax.set_xlabel("angle to the nearest sample (°)")
            ax.set_ylabel(label)
            ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
