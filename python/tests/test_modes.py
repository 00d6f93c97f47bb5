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

from conftest import real_stores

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


@pytest.mark.parametrize("mode", ["lmip", "dsmip", "dsmip_simple"])
def test_rls_gives_the_same_image_from_the_store(stores, mode):
    src, st = stores["ct"]
    # lmip reads the RLS-PRI at prominence 0 only (with a prominence it reads the LS-PRI).
    for depth in ("ramp", "exponential"):
        for vid in VIEWS:
            a = pixelray.render(st, vid, mode=mode, tf="ct_bone", depth=depth, lmip_threshold=THRESHOLD, lmip_prominence=0.0)
            b = pixelray.render(st, vid, mode=mode, tf="ct_bone", depth=depth, lmip_threshold=THRESHOLD, lmip_prominence=0.0, use_rls=False)
            np.testing.assert_allclose(a, b, atol=TOL["rls_vs_ls_atol"], err_msg=f"{mode} {depth} view {vid}")
