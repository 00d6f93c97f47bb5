"""The mode registry against the brute-force oracle on real volumes: every mode the core
knows renders from a store and from the oracle (original volume, fine step, float64) at two
view samples of a CT, an MRI and a simulation. Tolerances live in testdata/mode_tolerances.json."""

import json
from pathlib import Path

import numpy as np
import pytest

import pixelray
from pixelray import _core, registry
from pixelray.depth import DepthFunction
from pixelray.tf import TransferFunction
from pixelray.volume_io import load_normalised

from conftest import real_stores, real_volume

TOL = json.loads((Path(__file__).resolve().parents[2] / "testdata" / "mode_tolerances.json").read_text())
MODES = list(registry.MODES)
DATASETS = {"ct": "ct_bone", "mri": "mri", "sim": "hot"}
VIEWS = (0, 7)
N = 48
DEPTH = DepthFunction.load("ramp")
THRESHOLD = 0.3
# A fine build step: the test is about the representation and the renderers, not about
# what a 0.5-voxel step misses on a sharp CT (bench/RESULTS.md reports the default step).
STEP = 0.1


def test_every_mode_has_tolerances():
    assert set(TOL["modes"]) == set(MODES), "a mode without tolerances cannot land"


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    return real_stores(tmp_path_factory, DATASETS, level=0, image_px=N, step_vox=STEP)


def oracle(src, view, mode, tf):
    return _core.oracle_render(load_normalised(src), src.spacing, list(view.direction), list(view.up), image_px=N, mode=mode,
                               tf_points=list(tf.points), density_scale=tf.density_scale, step_vox=0.05, tie=tf.tie,
                               depth_kind=DEPTH.kind, depth_params=list(DEPTH.params), lmip_threshold=THRESHOLD)


def errors(img, truth):
    """p99 and max absolute error (over RGBA of pixels either image covers) and PSNR (RGBA)."""
    hit = (img[..., 3] > 0) | (truth[..., 3] > 0)
    e = np.abs(img[hit] - truth[hit])
    mse = np.mean((img - truth) ** 2)
    return float(np.percentile(e, 99)), float(e.max()), float(10 * np.log10(1 / max(mse, 1e-20)))


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("kind", list(DATASETS))
def test_mode_matches_the_oracle(stores, kind, mode):
    src, st = stores[kind]
    tf = TransferFunction.load(DATASETS[kind])
    tol = TOL["modes"][mode]
    for vid in VIEWS:
        v = st.view(vid)
        img = pixelray.render(st, v, mode=mode, tf=tf, depth=DEPTH, lmip_threshold=THRESHOLD)
        assert img[..., 3].max() > 0, f"{kind} view {vid} {mode}: empty image"
        p99, worst, psnr = errors(img.astype(np.float64), oracle(src, v, mode, tf))
        msg = f"{kind} view {vid} {mode}: p99 {p99 * 255:.2f}/255, max {worst * 255:.1f}/255, PSNR {psnr:.1f} dB"
        print(msg)
        assert p99 <= tol["p99_255"] / 255, msg
        assert psnr >= tol["psnr_db"], msg


@pytest.mark.parametrize("kind", list(DATASETS))
def test_a_derived_antipode_renders_as_the_view_cast_from_its_side(stores, kind, tmp_path):
    """The store holds one view of each antipodal pair (format 3): view 7 is view 4 seen from
    behind, mirrored and its splines reversed. Cast on its own (a build storing every view), it
    gives the same image in every mode up to the two casts' own errors: each meets the mode's
    tolerance against the oracle, so they differ by at most twice the p99 and 6 dB of PSNR."""
    src, st = stores[kind]
    v = st.view(7)
    assert v.antipode_of == 4
    full = pixelray.open_store(pixelray.build(src, out=tmp_path / "full.pri", level=0, image_px=N, step_vox=STEP, epsilon=0.005,
                                              antipodes=False, progress=False))
    w = full.view(7)
    assert w.antipode_of is None
    tf = TransferFunction.load(DATASETS[kind])
    for mode in MODES:
        tol = TOL["modes"][mode]
        a, b = (pixelray.render(x, 7, mode=mode, tf=tf, depth=DEPTH, lmip_threshold=THRESHOLD).astype(np.float64) for x in (st, full))
        truth = oracle(src, w, mode, tf)
        pb = errors(b, truth)
        p99, worst, psnr = errors(a, b)
        msg = f"{kind} {mode}: derived against cast p99 {p99 * 255:.2f}/255, PSNR {psnr:.1f} dB (cast against the oracle {pb[2]:.1f} dB)"
        print(msg)
        assert a[..., 3].max() > 0 and pb[0] <= tol["p99_255"] / 255, msg
        assert p99 <= 2 * tol["p99_255"] / 255 and psnr >= tol["psnr_db"] - 6, msg


@pytest.mark.parametrize("kind,tf_name", [("mri", "ct_bone"), ("sim", "hot")])
def test_pre_integration_stays_near_the_exact_integral_on_long_dense_segments(kind, tf_name, tmp_path):
    """The default store (quality target) leaves long segments where the data is smooth; the
    level-pair table scaled to one of them that is nearly opaque gave its average colour, and
    on the MRI under ct_bone the pre-integration's worst pixel was 2.2× the exact integral's
    error (4.7/255 against 2.2/255, view 8). Composited in pieces it stays within 1.5×."""
    src = real_volume(kind)
    st = pixelray.open_store(pixelray.build(src, out=tmp_path / "s.pri", level=0, image_px=64, progress=False))
    tf = TransferFunction.load(tf_name)
    data = load_normalised(src)
    pre = exact = 0.0
    for vid in (0, 1, 4, 5, 8):
        v = st.view(vid)
        truth = _core.oracle_render(data, src.spacing, list(v.direction), list(v.up), image_px=64, mode="emission_absorption",
                                    tf_points=list(tf.points), density_scale=tf.density_scale, step_vox=0.05, tie=tf.tie)
        pre = max(pre, float(np.abs(v.sample().render("emission_absorption", tf.core) - truth).max()))
        exact = max(exact, float(np.abs(v.sample().render("emission_absorption", tf.core, integrator="exact") - truth).max()))
    print(f"{kind} {tf_name}: preintegrated max {pre * 255:.2f}/255, exact {exact * 255:.2f}/255")
    assert pre <= 1.5 * exact, f"preintegrated {pre * 255:.2f}/255 against exact {exact * 255:.2f}/255"


@pytest.mark.parametrize("mode", ["lmip", "dsmip", "dsmip_simple"])
def test_rls_gives_the_same_image_from_the_store(stores, mode):
    src, st = stores["ct"]
    # lmip reads the RLS-PRI at prominence 0 only (with a prominence it reads the LS-PRI).
    for depth in ("ramp", "exponential"):
        for vid in VIEWS:
            a = pixelray.render(st, vid, mode=mode, tf="ct_bone", depth=depth, lmip_threshold=THRESHOLD, lmip_prominence=0.0)
            b = pixelray.render(st, vid, mode=mode, tf="ct_bone", depth=depth, lmip_threshold=THRESHOLD, lmip_prominence=0.0, use_rls=False)
            np.testing.assert_allclose(a, b, atol=TOL["rls_vs_ls_atol"], err_msg=f"{mode} {depth} view {vid}")


def _cast_sample(vol, d, n, tile=32):
    """The view along `d` at `n`² cast with the build's defaults, as a renderable sample."""
    cam = vol.camera(list(d), None, n)
    r = _core.cast_view(vol, list(d), list(cam["up"]), image_px=n, epsilon=0.005, tile_px=tile)
    return _core.ViewSample(r["mm"], ls_counts=r["ls_counts"], ls_knots=r["ls_knots"], rls_counts=r["rls_counts"], rls_knots=r["rls_knots"],
                            rls_run_start=r["rls_run_start"], tile_px=tile, diameter=2 * cam["radius"])


def _random_views(vol, n, *, seed, count):
    """`count` random unit directions (seeded) and each one's default up vector at `n`²."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        yield d, list(vol.camera(list(d), None, n)["up"])


def test_minip_reaches_the_valleys_between_the_samples():
    """Inside the brain of the MRI (a crop whose rays meet no background) the lowest value of
    a ray lies between samples: MinIP from the knots' minimum alone was off by p99 4.1–5.5/255
    (max 8.4) against the oracle; the cast now searches beside the sampled minima, as it does
    beside the maxima for MIP."""
    from conftest import DATA, REAL

    real = DATA / REAL["mri"][0]
    if not real.exists():
        pytest.skip(f"shared data {real} is not present")
    brain = np.fromfile(real, "<u1").reshape(189, 233, 197)[80:120, 90:150, 70:130]
    data = np.ascontiguousarray(brain, dtype=np.float32) / 255.0
    sp = (1.0, 1.0, 1.0)
    vol = _core.Volume(data, sp)
    tf = TransferFunction.load("grey_ramp")
    n = 96
    for d, up in _random_views(vol, n, seed=3, count=3):
        img = _cast_sample(vol, d, n).render("minip", tf.core)[..., :3]
        truth = _core.oracle_render(data, sp, list(d), up, image_px=n, mode="minip", tf_points=list(tf.points),
                                    density_scale=tf.density_scale, step_vox=0.02, tie=tf.tie)[..., :3]
        hit = truth.max(axis=-1) > 0
        e = np.abs(img - truth)[hit] * 255
        assert hit.sum() > n * n // 4
        assert np.percentile(e, 99) <= 1.0 and e.max() <= 2.5, f"MinIP along {np.round(d, 2)}: p99 {np.percentile(e, 99):.2f}/255, max {e.max():.2f}/255"


def test_mip_under_a_steep_tf_reaches_the_peaks_below_the_knot_tolerance():
    """The peak knots come only where a peak rises more than ε/2 above its sample; under the
    steep `ct_vessels` TF the rest showed: MIP on headsq_ct was p99 2.1–2.3/255 against the
    oracle. The MM-PRI's max is now widened to the true peaks beside the sampled maxima."""
    from conftest import real_volume

    src = real_volume("ct_head")
    data = load_normalised(src)
    vol = _core.Volume(data, src.spacing)
    tf = TransferFunction.load("ct_vessels")
    n = 128
    for d, up in _random_views(vol, n, seed=7, count=2):
        img = _cast_sample(vol, d, n).render("mip", tf.core)
        truth = _core.oracle_render(data, src.spacing, list(d), up, image_px=n, mode="mip", tf_points=list(tf.points),
                                    density_scale=tf.density_scale, step_vox=0.02, tie=tf.tie)
        hit = (img[..., 3] > 0) | (truth[..., 3] > 0)
        e = np.abs(img[..., :3] - truth[..., :3])[hit] * 255
        assert hit.sum() > n * n // 8
        assert np.percentile(e, 99) <= 1.5, f"MIP along {np.round(d, 2)}: p99 {np.percentile(e, 99):.2f}/255"
