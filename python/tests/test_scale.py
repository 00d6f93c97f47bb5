"""The brick-major, out-of-core build (docs/scale.md): bricks against the whole-volume cast,
the ε bound per ray, bytes read, memory held, and a cluster that loses a worker."""

import importlib
import json
import os
import signal
import threading
import time
import weakref

import numpy as np
import pytest

import pixelray
from pixelray import _core
from pixelray.registry import DEFAULT_QUALITY_DB
from pixelray.tf import TransferFunction
from pixelray.volume_io import Box, load_normalised
from pixelray.volume_io.base import ArrayVolume

from conftest import real_volume, tree_digest

build_mod = importlib.import_module("pixelray.precompute.build")


def psnr(a, b):
    mse = float(np.mean((a - b) ** 2))
    return np.inf if mse == 0 else 10 * np.log10(1.0 / mse)


#: The ε at which bricks and the whole cast agree to 55 dB (emission–absorption).
FINE_EPSILON = 0.005


@pytest.fixture(scope="module")
def one_brick(tmp_path_factory):
    """Each real volume (16-bit, float) built as one brick (the whole-volume cast), and with
    the exact extrema of the trilinear field as its MM-PRI (the ground truth of MIP), and at
    ε = 0.005; and the float64 oracle's emission–absorption image of each view under ct_bone
    (step 0.1 voxel)."""
    tf = TransferFunction.load("ct_bone")
    out = {}
    for kind in ("ct_head", "sim"):
        src = real_volume(kind)
        d = tmp_path_factory.mktemp(f"whole-{kind}")
        args = dict(level=0, image_px=64, tile_px=16, brick=4096, progress=False)
        whole = pixelray.open_store(pixelray.build(src, out=d / "s.pri", **args))
        exact = pixelray.open_store(pixelray.build(src, out=d / "exact.pri", exact_mm=True, **args))
        fine = pixelray.open_store(pixelray.build(src, out=d / "fine.pri", epsilon=FINE_EPSILON, **args))
        data = load_normalised(src)
        oracle = [_core.oracle_render(data, src.spacing, list(v.camera["direction"]), list(v.camera["up"]), image_px=64, mode="emission_absorption",
                                      tf_points=list(tf.points), density_scale=tf.density_scale, tie=tf.tie, step_vox=0.1)[..., :3] for v in whole.views]
        out[kind] = (src, whole, exact, fine, oracle)
    return out


@pytest.mark.parametrize("kind", ["ct_head", "sim"])
@pytest.mark.parametrize("brick", [16, 40])
@pytest.mark.parametrize("presimplify", [True, False])
def test_brick_builds_render_as_the_whole_volume_cast(one_brick, tmp_path, kind, brick, presimplify):
    """MIP: the bricks' maxima are never more than 1/255 below the whole cast's, nor above the
    field's true maximum (a brick's knots where rays cross its faces are exact samples, so they
    may find peaks the whole cast's steps pass over). Emission–absorption: at ε = 0.005 the
    bricks' images are the whole cast's to 55 dB or more; with the defaults each view of the
    bricks is as faithful to the oracle as the whole cast's view (within 0.25 dB), and meets
    the quality target. (The two builds' splines are each within ε of the ray, not of each
    other: at the ε the quality target chooses here, about 0.02, the two images differ by about
    as much as each differs from the oracle, so there their PSNR against each other measures
    ε, not the bricks.)"""
    src, whole, exact, fine, oracle = one_brick[kind]
    st = pixelray.open_store(pixelray.build(src, out=tmp_path / "b.pri", level=0, image_px=64, tile_px=16, brick=brick, presimplify=presimplify, progress=False))
    assert len(build_mod.brick_boxes(src.shape, brick)) > 1
    worst_below, worst_above, worst_loss, worst_ea, worst_fine = 0.0, 0.0, -np.inf, np.inf, np.inf
    for a, b, e, o in zip(whole.views, st.views, exact.views, oracle):
        ma, mb, me = a.mm()[..., 1], b.mm()[..., 1], e.mm()[..., 1]
        assert np.array_equal(np.isnan(ma), np.isnan(mb))
        hit = ~np.isnan(ma)
        worst_below = max(worst_below, float((ma - mb)[hit].max()))
        worst_above = max(worst_above, float((mb - me)[hit].max()))
        ra = pixelray.render(whole, a, mode="emission_absorption", tf="ct_bone")
        rb = pixelray.render(st, b, mode="emission_absorption", tf="ct_bone")
        pa, pb = psnr(ra[..., :3], o), psnr(rb[..., :3], o)
        worst_loss, worst_ea = max(worst_loss, pa - pb), min(worst_ea, pb)
    bricked = pixelray.open_store(pixelray.build(src, out=tmp_path / "f.pri", level=0, image_px=64, tile_px=16, brick=brick, presimplify=presimplify,
                                                 epsilon=FINE_EPSILON, progress=False))
    for a, b in zip(fine.views, bricked.views):
        ra = pixelray.render(fine, a, mode="emission_absorption", tf="ct_bone")
        rb = pixelray.render(bricked, b, mode="emission_absorption", tf="ct_bone")
        worst_fine = min(worst_fine, psnr(ra, rb))
    assert worst_fine >= 55, f"emission-absorption {worst_fine:.1f} dB from the whole cast's at ε {FINE_EPSILON}"
    assert worst_below <= 1 / 255, f"MIP {worst_below * 255:.2f}/255 below the whole volume's"
    assert worst_above <= 1 / 255, f"MIP {worst_above * 255:.2f}/255 above the field's maximum"
    assert worst_loss <= 0.25, f"emission-absorption {worst_loss:.2f} dB further from the oracle than the whole cast's"
    assert worst_ea >= DEFAULT_QUALITY_DB, f"emission-absorption {worst_ea:.1f} dB from the oracle"
    # The histogram the bricks measured is the whole volume's.
    assert st.volume["histogram"] == whole.volume["histogram"]
    assert sum(st.volume["histogram"]) == int(np.prod(src.shape))


@pytest.mark.parametrize("kind", ["ct_head", "sim"])
def test_every_original_sample_is_within_epsilon_of_the_merged_ray(kind):
    """Through the build's own tasks (before quantisation): each ray's samples on its step
    grid, evaluated directly, lie within ε of the spline merged from its bricks."""
    src = real_volume(kind)
    eps, px = 0.01, 48
    req = build_mod.BuildRequest(0, px, eps, "uniform", 0.5, "lokovic_veach", 16, "icosahedron", brick=24)
    lo, hi = src.value_range
    dims = [src.shape[2], src.shape[1], src.shape[0]]
    vol = _core.Volume(pixelray.volume_io.load_normalised(src), src.spacing)
    build_mod._SOURCES["test"] = src
    for d in ([0.3, -0.5, 0.8], [1.0, 0.0, 0.0]):
        cam = _core.camera(dims, list(src.spacing), d, None, px)
        v = build_mod.ViewSpec(0, tuple(cam["direction"]), tuple(cam["up"]))
        outs = [build_mod._cast_brick(build_mod.BrickRequest("test", (src.path, ()), b, src.shape, src.spacing, (lo, hi), (v,), req, False))
                for b in build_mod.brick_boxes(src.shape, req.brick)]
        split = [o["parts"][0].by_tile() for o in outs if 0 in o["parts"]]
        tiles = {}
        for t in range(9):
            parts = [sp[t] for sp in split if t in sp]
            if parts:
                tiles[t] = build_mod._merge_tile(parts, t, req)
        pri = build_mod.assemble_view(tiles, px, 16)
        offs = np.asarray(_core.tile_order(px, 16))
        counts_in_order = pri["ls_counts"].ravel()[offs]
        starts = np.concatenate(([0], np.cumsum(counts_in_order))).astype(np.int64)
        where = {int(p): i for i, p in enumerate(offs)}
        checked = 0
        for iy in range(0, px, 3):
            for ix in range(0, px, 3):
                orig = _core.cast_ray(vol, list(v.direction), list(v.up), image_px=px, ix=ix, iy=iy)
                i = where[iy * px + ix]
                knots = pri["ls_knots"][int(starts[i]):int(starts[i + 1])]
                assert (orig.shape[0] == 0) == (knots.shape[0] == 0)
                if orig.shape[0] == 0:
                    continue
                assert np.all(np.diff(knots[:, 0]) > 0)
                err = np.abs(np.interp(orig[:, 0], knots[:, 0], knots[:, 1]) - orig[:, 1]).max()
                assert err <= eps + 2e-5, f"pixel ({ix}, {iy}) of {d}: {err}"
                checked += 1
        assert checked > 50


class CountingVolume(ArrayVolume):
    """A source that counts the bytes it hands out and how many read arrays are alive."""

    def __init__(self, array, value_range):
        super().__init__("counting.npy", array, (1.0, 1.0, 1.0), value_range=value_range)
        self.bytes_read = 0
        self.live = 0
        self.most_live = 0
        self._lock = threading.Lock()

    def _gone(self):
        with self._lock:
            self.live -= 1

    def read(self, box: Box) -> np.ndarray:
        a = np.array(super().read(box))
        with self._lock:
            if not hasattr(self, "times_read"):
                self.times_read = np.zeros(self.shape, np.uint8)
            self.times_read[box.slices()] += 1
            self.bytes_read += a.nbytes
            self.live += 1
            self.most_live = max(self.most_live, self.live)
        weakref.finalize(a, self._gone)
        return a


def _calibration_reads(shape):
    """1 where the quality target's calibration reads a point (its central crop), else 0."""
    from pixelray.precompute import quality

    m = np.zeros(shape, np.int64)
    m[tuple(slice(lo, hi) for lo, hi in quality.central_crop(shape))] = 1
    return m


@pytest.mark.parametrize("dtype", ["u1", "<u2", "<f4"])
def test_a_level_2_build_reads_the_volume_once_and_holds_few_bricks(tmp_path, dtype):
    src0 = real_volume("sim")
    data = src0.read(Box(0, 64, 0, 64, 0, 64))
    lo, hi = float(data.min()), float(data.max())
    if dtype != "<f4":
        data = np.round((data - lo) / (hi - lo) * np.iinfo(np.dtype(dtype)).max).astype(dtype)
        lo, hi = 0.0, float(np.iinfo(np.dtype(dtype)).max)
    src = CountingVolume(data, (lo, hi))
    brick, threads = 16, 2
    st = pixelray.open_store(pixelray.build(src, out=tmp_path / "s.pri", level=2, image_px=32, tile_px=16, brick=brick, threads=threads, progress=False))
    assert st.complete and len(st.views) == 162
    # The quality target's calibration reads its central crop (here the whole 64³) once more.
    cal = _calibration_reads(data.shape)
    assert st.meta["summary"]["last_build_calibration_bytes_read"] == cal.sum() * data.itemsize
    reads = src.bytes_read - cal.sum() * data.itemsize
    assert reads <= 1.05 * data.nbytes, f"read {reads / data.nbytes:.3f}× the volume"
    assert st.meta["summary"]["last_build_bytes_read"] == src.bytes_read
    # Every point is read, and only the far faces of the probed bricks (read whole) twice:
    # the other bricks take their far faces from the next bricks' reads.
    probed = len(build_mod.probe_bricks(64, threads))
    times = src.times_read - cal
    assert times.min() == 1
    assert int(times.sum()) - data.size <= probed * 3 * (brick + 1) ** 2
    # Raw points of a few bricks per thread are alive at a time (reads wait for the casts two
    # bricks per thread before them), not a slab's (16 of the 64 bricks here).
    assert src.most_live <= 3 * threads + 1


def test_a_volume_without_a_range_is_measured_once_by_the_build_s_workers(tmp_path):
    """A source with no value range gets it measured brick by brick on the build's threads
    (each point read once, NaN/inf left out with one warning), before a build that then reads
    the volume once more; the store records the measured range."""
    data = real_volume("sim").read(Box(0, 64, 0, 64, 0, 64)).copy()
    data[3, 4, 5] = np.nan
    src = CountingVolume(data, None)
    with pytest.warns(UserWarning, match="1 NaN/inf voxels"):
        st = pixelray.open_store(pixelray.build(src, out=tmp_path / "s.pri", level=0, image_px=32, tile_px=16, brick=16, threads=2, progress=False))
    finite = data[np.isfinite(data)]
    assert st.meta["volume"]["value_range"] == [float(finite.min()), float(finite.max())]
    cal = _calibration_reads(data.shape)
    assert (src.times_read - cal).min() == 2  # once for the range, once for the build (and the calibration's crop)
    assert src.bytes_read - cal.sum() * data.itemsize <= 2.05 * data.nbytes
    assert st.meta["summary"]["last_build_bytes_read"] - st.meta["summary"]["last_build_calibration_bytes_read"] <= 1.05 * data.nbytes
    assert "range" in st.meta["summary"]["last_build_stage_seconds"]


def test_a_4096_cube_plans_a_graph_of_bounded_size(tmp_path):
    """The plan of a level-2 build of a 4096³ volume, made as the build makes it (the volume is
    never read): bricks of 256 by default, every brick reaching every view, and one pass's task
    graph of about 0.7 M tasks, not the 5.3 M of bricks of 128."""
    shape = (4096, 4096, 4096)
    # 16³ bricks of 128 cells is the most a default build cuts; one more layer doubles the edge.
    assert build_mod.auto_brick((256, 256, 256)) == 128 and build_mod.auto_brick((2049, 2049, 2049)) == 128
    assert build_mod.auto_brick((2050, 2049, 2049)) == 256
    assert build_mod.auto_brick((16384, 16384, 16384)) == build_mod.MAX_AUTO_BRICK
    brick = build_mod.auto_brick(shape)
    assert brick == 256
    req = build_mod.BuildRequest(2, 512, 0.005, "uniform", 0.5, "lokovic_veach", 64, "icosahedron", brick=brick)
    dirs, ups = [], []
    for d in _core.view_sphere("icosahedron", 2)[0]:
        cam = _core.camera([4096] * 3, [1.0] * 3, [-float(c) for c in d], None, 512)
        dirs.append(tuple(cam["direction"]))
        ups.append(tuple(cam["up"]))
    views = [build_mod.ViewSpec(i, d, u) for i, (d, u) in enumerate(zip(dirs, ups))]
    boxes = build_mod.brick_boxes(shape, brick)[::-1]
    reach = build_mod.tiles_reached(boxes, views, shape, (1.0, 1.0, 1.0), req)
    assert reach.shape == (4096, 162) and reach.dtype == np.uint32
    # A brick's projection is at most 256·√3 / (4095·√3) × 512 + 3 = 35 px wide (the rectangle is
    # widened by a pixel): it reaches one to four tiles of 64 px of every view.
    assert reach.min() == 1 and reach.max() == 4
    bricks = [build_mod.BrickRequest("k", ("p", ()), b, shape, (1.0, 1.0, 1.0), (0.0, 1.0), tuple(views), req, False, None) for b in boxes]
    writer = type("W", (), {"path": tmp_path})()
    dsk, keys = build_mod._graph(bricks, views, writer, req, shape, (1.0, 1.0, 1.0), local=True, reach=reach)
    assert len(keys) == 162 + 1
    assert len(dsk) < 700_000


def test_passes_follow_the_memory_budget(tmp_path):
    """A budget too small for every view's parts at once splits the views into passes, each
    reading the volume once; the store is the same as a one-pass build's."""
    src = real_volume("sim")
    one = pixelray.build(src, out=tmp_path / "one.pri", level=1, image_px=32, tile_px=16, brick=32, progress=False)
    many = pixelray.build(src, out=tmp_path / "many.pri", level=1, image_px=32, tile_px=16, brick=32, progress=False, memory_budget_bytes=256 << 10)
    s1, s2 = pixelray.open_store(one), pixelray.open_store(many)
    assert s1.meta["summary"]["last_build_passes"] == 1
    assert s2.meta["summary"]["last_build_passes"] > 1
    # The first pass reads the probed bricks whole (far faces too); every later pass reads each
    # point once.
    vol_bytes = int(np.prod(src.shape)) * src.dtype.itemsize
    assert s2.meta["summary"]["last_build_bytes_read"] == s1.meta["summary"]["last_build_bytes_read"] + (s2.meta["summary"]["last_build_passes"] - 1) * vol_bytes
    assert tree_digest(one / "views") == tree_digest(many / "views")


def test_a_cluster_build_survives_a_killed_worker(tmp_path):
    """SIGKILL one of two worker processes mid-build: the build completes, and its views are
    byte-identical to an uninterrupted build's."""
    import distributed

    src = real_volume("sim")
    args = dict(level=2, image_px=40, tile_px=16, brick=32, progress=False)
    ref = pixelray.build(src, out=tmp_path / "ref.pri", **args)
    out = tmp_path / "killed.pri"
    killed = {}
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        pids = client.run(os.getpid)

        def killer():
            deadline = time.monotonic() + 120
            views = out / "views"
            while time.monotonic() < deadline:
                if views.exists() and sum(1 for p in views.iterdir() if p.is_dir()) >= 1:
                    pid = sorted(pids.values())[0]
                    killed["views_done"] = sum(1 for p in views.iterdir() if p.is_dir())
                    os.kill(pid, signal.SIGKILL)
                    killed["pid"] = pid
                    return
                time.sleep(0.01)

        t = threading.Thread(target=killer)
        t.start()
        pixelray.build(src, out=out, scheduler=client, **args)
        t.join()
    assert "pid" in killed, "the build finished before a worker could be killed"
    assert killed["views_done"] < 162
    st = pixelray.open_store(out)
    assert st.complete and len(st.views) == 162
    assert tree_digest(out / "views") == tree_digest(ref / "views")
    a = json.loads((out / "zarr.json").read_text())["attributes"]["pixelray"]
    b = json.loads((ref / "zarr.json").read_text())["attributes"]["pixelray"]
    assert a["volume"] == b["volume"] and a["views"] == b["views"]


@pytest.mark.parametrize("args, message", [
    (["--memory-limit", "lots"], "is not a size"),
    (["--memory-limit", "1MB"], "below 64 MiB"),
    (["--workers", "0"], "--workers 0 must be"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "exclusive"),
    (["--brick", "2"], "brick size 2"),
])
def test_bad_cluster_options_are_one_sentence(tmp_path, capsys, args, message):
    from pixelray.cli import main

    src = real_volume("sim")
    rc = main(["build", src.path, "--spacing", "1,1,1", "--out", str(tmp_path / "s.pri"), "--level", "0", "--image-px", "16", "--no-progress", *args])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and "Traceback" not in err


def _pyramid(path, levels=3):
    """An OME-Zarr pyramid of blobs: level k has half the points of level k-1 per axis (every
    second one), `scale` transforms in (z, y, x)."""
    import zarr

    from conftest import blobs

    a = (blobs((65, 65, 65)) * 300).astype("<u2")
    g = zarr.open_group(str(path), mode="w")
    datasets = []
    for k in range(levels):
        lv = a[:: 1 << k, :: 1 << k, :: 1 << k]
        g.create_array(str(k), data=np.ascontiguousarray(lv), chunks=(16, 16, 16))
        datasets.append({"path": str(k), "coordinateTransformations": [{"type": "scale", "scale": [float(1 << k)] * 3}]})
    g.attrs["ome"] = {"version": "0.5", "multiscales": [{"axes": [{"name": n, "type": "space"} for n in "zyx"], "datasets": datasets}]}
    return path, a


@pytest.mark.parametrize("image_px, level", [(16, 2), (32, 1), (128, 0)])
def test_an_ome_zarr_pyramid_casts_the_level_that_matches_the_pixels(tmp_path, image_px, level):
    p, a = _pyramid(tmp_path / "p.ome.zarr")
    st = pixelray.open_store(pixelray.build(p, out=tmp_path / "s", level=0, image_px=image_px, tile_px=8, progress=False))
    v = st.volume
    assert v["source_level"] == level and v["source_levels"] == 3
    n = 64 // (1 << level) + 1
    assert v["dims"] == [n, n, n] and v["spacing"] == [float(1 << level)] * 3
    # Only that level is read: not the finest one (the calibration's crop of it once more).
    summ = st.meta["summary"]
    assert summ["last_build_calibration_bytes_read"] == _calibration_reads((n, n, n)).sum() * 2
    assert summ["last_build_bytes_read"] - summ["last_build_calibration_bytes_read"] <= 1.05 * n**3 * 2


def test_source_level_overrides_the_choice_and_bad_levels_are_refused(tmp_path, capsys):
    from pixelray.cli import main

    p, _ = _pyramid(tmp_path / "p.ome.zarr")
    assert main(["build", str(p), "--out", str(tmp_path / "s"), "--level", "0", "--image-px", "16", "--tile-px", "8", "--source-level", "0",
                 "--no-progress"]) == 0
    assert pixelray.open_store(tmp_path / "s").volume["source_level"] == 0
    assert main(["build", str(p), "--out", str(tmp_path / "t"), "--level", "0", "--source-level", "3", "--no-progress"]) == 2
    assert "levels 0..2" in capsys.readouterr().err
    np.save(tmp_path / "v.npy", np.ones((8, 8, 8), np.float32))
    assert main(["build", str(tmp_path / "v.npy"), "--out", str(tmp_path / "u"), "--level", "0", "--source-level", "1", "--no-progress"]) == 2
    assert "multiscale" in capsys.readouterr().err
