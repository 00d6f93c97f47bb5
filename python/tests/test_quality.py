"""The build's quality target (precompute/quality.py, docs/cli.md "Quality target"): ε chosen so
that emission–absorption meets a PSNR target against the fine-step oracle under every
reference TF, checked against the independent oracle on real volumes."""

import subprocess
import sys

import numpy as np
import pytest

import pixelray
from pixelray import _core
from pixelray.precompute import quality
from pixelray.precompute.build import base_epsilon_for
from pixelray.store.format import Quantiser, knot_step_for
from pixelray.store.writer import StoreWriter
from pixelray.tf import PRESETS, TransferFunction
from pixelray.volume_io import load_normalised
from conftest import real_volume


def _psnr(a, b):
    return 10 * np.log10(1.0 / max(float(np.mean((a[..., :3].astype(np.float64) - b[..., :3]) ** 2)), 1e-20))


def test_the_calibration_reference_agrees_with_the_float64_oracle():
    """The calibration's stand-in for the oracle (the cast at step 0.1 with every knot kept,
    pre-integrated) is the oracle to 60 dB or more under every preset, far above any target."""
    src = real_volume("ct_head")
    data = load_normalised(src)
    vol = _core.Volume(data, src.spacing)
    tfs = {k: TransferFunction.load(k) for k in PRESETS}
    for v in _core.view_sphere("icosahedron", 0)[0][:2]:
        cam = vol.camera([-float(c) for c in v], None, 48)
        ours = quality.reference_images(vol, cam, tfs, 48)
        for name, tf in tfs.items():
            ref = _core.oracle_render(data, src.spacing, list(cam["direction"]), list(cam["up"]), image_px=48, mode="emission_absorption",
                                      tf_points=list(tf.points), density_scale=tf.density_scale, tie=tf.tie, step_vox=0.1)
            assert ref[..., 3].max() > 0.1, name
            assert _psnr(ours[name], ref) >= 60.0, name


@pytest.fixture(scope="module")
def sim_store(tmp_path_factory):
    """The float simulation built with the defaults (the quality target chooses ε)."""
    src = real_volume("sim")
    return src, pixelray.open_store(pixelray.build(src, out=tmp_path_factory.mktemp("q") / "s.pri", level=0, image_px=96, progress=False))


def test_a_default_build_meets_its_target_against_the_oracle_under_every_preset(sim_store):
    src, st = sim_store
    b = st.build_params
    cal = b["calibration"]
    assert b["quality_db"] == 45.0 and b["quality_tfs"] == list(PRESETS) and cal["met"] and cal["epsilon"] == b["epsilon"]
    # Far fewer knots than the old fixed default where the data allows it (0.025 measured).
    assert b["epsilon"] > 0.01
    assert min(cal["psnr_db"].values()) >= 45.5
    data = load_normalised(src)
    for v in st.views[:3]:
        cam, sample = v.camera, v.sample()
        for name in PRESETS:
            tf = TransferFunction.load(name)
            ref = _core.oracle_render(data, src.spacing, list(cam["direction"]), list(cam["up"]), image_px=96, mode="emission_absorption",
                                      tf_points=list(tf.points), density_scale=tf.density_scale, tie=tf.tie, step_vox=0.1)
            assert _psnr(sample.render("emission_absorption", tf.core), ref) >= 45.0, (v.id, name)


def test_each_stored_view_has_its_own_epsilon_and_meets_the_target_from_both_sides(sim_store):
    """The calibration chooses ε view by view: each stored view's, the store's ε the smallest
    of them, and every view, a derived antipode too, meets the target against the oracle."""
    src, st = sim_store
    b = st.build_params
    own = quality.view_epsilons(b["calibration"])
    stored = sorted(v.id for v in st.views if v.antipode_of is None)
    assert sorted(own) == stored and b["calibration"]["views"] == len(stored)
    assert b["epsilon"] == min(own.values()) and max(own.values()) > 1.1 * min(own.values())
    data = load_normalised(src)
    for v in st.views:
        cam, sample = v.camera, v.sample()
        for name in ("ct_vessels", "soft_tissue"):
            tf = TransferFunction.load(name)
            ref = _core.oracle_render(data, src.spacing, list(cam["direction"]), list(cam["up"]), image_px=96, mode="emission_absorption",
                                      tf_points=list(tf.points), density_scale=tf.density_scale, tie=tf.tie, step_vox=0.1)
            assert _psnr(sample.render("emission_absorption", tf.core), ref) >= 45.0, (v.id, name)


def _knots(st, vid):
    v = st.view(vid)
    return int(v.ls()[0].sum()), int(v.ls_base()[0].sum())


def test_a_view_is_cast_simplified_and_layered_at_its_own_epsilon(tmp_path):
    """A view whose ε is above the store's is built with it: fewer knots, and a coarser base
    layer where its ε sets that layer's (`base_epsilon_for`), than in a build at the store's
    one ε; a view at the store's ε is the same in both."""
    src = real_volume("ct_head")
    st = pixelray.open_store(pixelray.build(src, out=tmp_path / "q.pri", level=0, image_px=32, quality_db=38.0, progress=False))
    own = quality.view_epsilons(st.build_params["calibration"])
    eps = st.build_params["epsilon"]
    assert min(own.values()) == eps and max(own.values()) > eps and eps > 0.025
    one = pixelray.open_store(pixelray.build(src, out=tmp_path / "e.pri", level=0, image_px=32, epsilon=eps, progress=False))
    assert quality.view_epsilons(one.build_params["calibration"]) == {}
    for vid, e in own.items():
        (k, base), (k1, base1) = _knots(st, vid), _knots(one, vid)
        if e == eps:
            assert (k, base) == (k1, base1), vid
        else:
            assert k < k1 and base <= base1, (vid, e)
            if base_epsilon_for(e) > base_epsilon_for(eps):
                assert base < base1, (vid, e)
    assert any(base_epsilon_for(e) > base_epsilon_for(eps) for e in own.values())
    # Its knot scalar codes are rounded to its own ε's step (16-bit codes here).
    assert st.quant.scalar_bits == 16
    for vid, e in own.items():
        a = st.view(vid)._arrays("ls_s", "ls_refine_s")
        assert all(int(np.max(c % knot_step_for(16, e), initial=0)) == 0 for c in a.values()), vid
    w = StoreWriter.reopen(st.path)
    cam = st.view(0).camera
    r = _core.cast_view(_core.Volume(load_normalised(src), src.spacing), list(cam["direction"]), list(cam["up"]), image_px=32, epsilon=eps, tile_px=32)
    order = _core.tile_order(32, 32)
    wide = knot_step_for(16, 4 * eps)
    assert wide > knot_step_for(16, eps)
    assert int(np.max(w.encode(r, order)["ls_s"] % wide)) > 0
    assert int(np.max(w.encode(r, order, epsilon=4 * eps)["ls_s"] % wide)) == 0


def test_the_views_epsilons_do_not_depend_on_how_many_cores_search_them(monkeypatch):
    """The views after the first are searched at once from the first view's ε: on one core or
    on four, every view gets the same ε and the same PSNR."""
    src = real_volume("ct_head")
    data = load_normalised(src)
    cast = {"tile_px": 32, "step_vox": 0.5, "peaks": True, "pin_extrema": True}
    quant = Quantiser(16, 0.5 / 8, "<u2")
    runs = []
    for cores in (1, 4):
        monkeypatch.setattr(quality.os, "cpu_count", lambda n=cores: n)
        seen = []
        cal = quality.calibrate(data, src.spacing, quality_db=40.0, cast=cast, quant=quant, image_px=32, on_view=lambda: seen.append(1))
        assert len(seen) == cal.views == 6 and cal.met
        runs.append(cal)
    assert runs[0].view_epsilon == runs[1].view_epsilon and runs[0].psnr_db == runs[1].psnr_db
    assert len(set(runs[0].view_epsilon.values())) > 1


def test_a_higher_target_chooses_a_smaller_epsilon_and_an_unreachable_one_says_so(tmp_path):
    src = real_volume("ct_head")
    eps = {}
    for q in (38.0, 48.0, 90.0):
        st = pixelray.open_store(pixelray.build(src, out=tmp_path / f"{q}.pri", level=0, image_px=32, quality_db=q, progress=False))
        eps[q] = st.build_params["calibration"]
    assert eps[38.0]["epsilon"] > 1.5 * eps[48.0]["epsilon"] and eps[38.0]["met"] and eps[48.0]["met"]
    assert eps[90.0]["epsilon"] == quality.LOWEST and not eps[90.0]["met"]
    r = subprocess.run([sys.executable, "-m", "pixelray.cli", "info", str(tmp_path / "90.0.pri")], capture_output=True, text=True)
    assert r.returncode == 0 and "target 90 dB" in r.stdout and "not reached" in r.stdout, r.stdout


def test_the_target_holds_for_the_tfs_named_and_a_resume_does_not_calibrate_again(tmp_path, monkeypatch):
    src = real_volume("ct_head")
    out = tmp_path / "s.pri"
    one = pixelray.open_store(pixelray.build(src, out=out, level=0, image_px=32, quality_tfs=["ct_bone"], progress=False)).build_params
    assert one["quality_tfs"] == ["ct_bone"] and list(one["calibration"]["psnr_db"]) == ["ct_bone"]
    every = pixelray.open_store(pixelray.build(src, out=tmp_path / "all.pri", level=0, image_px=32, progress=False)).build_params
    # One TF is a weaker demand than all six.
    assert one["epsilon"] >= every["epsilon"]
    # A resume (views removed) takes the store's calibration as it is.
    import shutil
    before = _knots(pixelray.open_store(out), 4)
    shutil.rmtree(out / "views" / "000004")

    def refuse(*_a, **_k):
        raise AssertionError("a resume calibrated again")

    monkeypatch.setattr(quality, "calibrate", refuse)
    st = pixelray.open_store(pixelray.build(src, out=out, level=0, image_px=32, quality_tfs=["ct_bone"], progress=False))
    assert st.build_params["epsilon"] == one["epsilon"] and len(st.views) == 12
    # The view built again has its own ε again (the same knots as before), not the store's.
    assert st.build_params["calibration"]["view_epsilon"] == one["calibration"]["view_epsilon"]
    assert _knots(st, 4) == before


@pytest.mark.parametrize("args,message", [
    (["--quality", "10dB"], "must be 20..90 dB"),
    (["--quality", "fast"], "could not convert"),
    (["--quality", "45", "--epsilon", "0.01"], "not both"),
    (["--quality-tf", "no_such_tf"], "no_such_tf"),
])
def test_bad_quality_options_are_one_line_errors(tmp_path, args, message):
    src = real_volume("sim")
    r = subprocess.run([sys.executable, "-m", "pixelray.cli", "build", str(src.path), "--out", str(tmp_path / "s.pri"), "--level", "0",
                        "--image-px", "16", *args], capture_output=True, text=True)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "s.pri").exists()
