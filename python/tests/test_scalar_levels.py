"""Every mode's fast path on 8-bit, 16-bit and float stores of ../shared/data against the exact
path, within the bounds of docs/render-modes.md ("16-bit and float stores")."""

import json
from pathlib import Path

import numpy as np
import pytest

import pixelray
from pixelray import _core
from pixelray.registry import MODES
from pixelray.tf import TransferFunction

from conftest import DATA, real_stores

N = 96
BOUNDS = json.loads((Path(__file__).resolve().parents[2] / "testdata" / "mode_tolerances.json").read_text())["levels_256"]
# The real volumes as they come (lidc_chest_ct 8-bit, headsq_ct int16, viscous_fingers
# float32) and a 16-bit copy of lidc_chest_ct (×257: the same image on 65,536 levels).
KINDS = ("ct", "ct_head", "sim")


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    out = {k: s for k, (_, s) in real_stores(tmp_path_factory, KINDS, level=0, image_px=N).items()}
    raw = DATA / "lidc_chest_ct_256x256x133_uint8.raw"
    wide = np.fromfile(raw, "<u1").reshape(133, 256, 256).astype(np.uint16) * 257
    d = tmp_path_factory.mktemp("ct16")
    np.save(d / "ct16.npy", wide)
    src = pixelray.open_volume(d / "ct16.npy", spacing=(1.40625, 1.40625, 2.5))
    out["ct16"] = pixelray.open_store(pixelray.build(src, out=d / "s.pri", level=0, image_px=N, epsilon=0.005, progress=False))
    return out


def test_the_stores_hold_the_scalars_they_should(stores):
    assert stores["ct"].quant.scalar_bits == 8
    assert all(stores[k].quant.scalar_bits == 16 for k in ("ct_head", "sim", "ct16"))


def _renders(view, mode, tf, **opts):
    s = view.sample(splines=True)
    a = s.render(mode, tf.core, **opts)
    b = s.render(mode, tf.core, exact_scalars=True, **opts)
    return a, b


def _diff(a, b):
    return np.abs(a - b).max(-1) * 255


@pytest.mark.parametrize("kind", ("ct_head", "sim", "ct16"))
@pytest.mark.parametrize("mode", MODES)
def test_a_16_bit_store_renders_on_256_levels_within_the_bound(stores, kind, mode):
    st = stores[kind]
    tf = TransferFunction.load("hot" if kind == "sim" else "ct_bone")
    worst = []
    for view in st.views[:3]:
        a, b = _renders(view, mode, tf)
        assert (a[..., 3] > 0).sum() > 200, "too few pixels lit"
        d = _diff(a, b)
        worst.append((d.max(), np.percentile(d, 99), (d > 1.5).mean()))
    mx, p99, over = (max(w[i] for w in worst) for i in range(3))
    b = BOUNDS[mode]
    assert mx <= b.get("max_255", 255), f"{mode}: max {mx:.2f}/255"
    assert p99 <= b.get("p99_255", 255), f"{mode}: p99 {p99:.2f}/255"
    assert over <= b.get("over_1_5", 1), f"{mode}: {over:.2%} of the pixels moved by more than 1.5/255"


def test_every_mode_has_a_bound_on_256_levels():
    assert set(BOUNDS) == set(MODES)


@pytest.mark.parametrize("mode", MODES)
def test_an_8_bit_store_renders_on_its_levels_as_on_floats(stores, mode):
    # On an 8-bit store the fast paths read the scalars' own levels: the same image as the
    # paths on floats (the same view with no levels), to single-precision rounding.
    view = stores["ct"].views[0]
    tf = TransferFunction.load("ct_bone")
    fast = view.sample(splines=True)
    lc, lk = view.ls()
    rc, rk, rs = view.rls()
    plain = _core.ViewSample(view.mm(), ls_counts=lc, ls_knots=lk, rls_counts=rc, rls_knots=rk, rls_run_start=rs.astype(np.uint8),
                             tile_px=view.store.tile_px, diameter=float(view.store.camera_params["depth"]))
    a, b = fast.render(mode, tf.core), plain.render(mode, tf.core)
    assert (a[..., 3] > 0).sum() > 200
    assert _diff(a, b).max() <= 0.05, mode


def test_exact_scalars_change_nothing_on_an_8_bit_store(stores):
    s = stores["ct"].views[0].sample(splines=True)
    tf = TransferFunction.load("ct_bone")
    for mode in MODES:
        assert np.array_equal(s.render(mode, tf.core), s.render(mode, tf.core, exact_scalars=True)), mode


@pytest.mark.parametrize("kind", ("ct_head", "sim", "ct16"))
def test_the_fast_path_of_a_16_bit_store_is_on_levels(stores, kind):
    # The two paths differ (by the rounding to 256 levels): the fast one reads the levels.
    view = stores[kind].views[0]
    tf = TransferFunction.load("hot" if kind == "sim" else "ct_bone")
    for mode in ("mip", "emission_absorption"):
        a, b = _renders(view, mode, tf)
        assert 0 < _diff(a, b).max(), mode
