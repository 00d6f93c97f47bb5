import os
import numpy as np
import pytest

import pixelray
from pixelray import _core, registry


def test_view_sphere_levels():
    dirs, levels, spacing = _core.view_sphere("icosahedron", 3)
    assert dirs.shape == (642, 3) and np.allclose(np.linalg.norm(dirs, axis=1), 1)
    assert list(np.bincount(levels)) == [12, 30, 120, 480]
    assert spacing[0][1] == pytest.approx(63.43, abs=0.01)
    near = _core.nearest_views("icosahedron", 3, list(dirs[100]), 3)
    assert near[0][0] == 100 and near[0][1] < 1e-6 and near[1][1] > 1


def test_simplify_binding_and_errors():
    t = np.arange(100, dtype=np.float32)
    k = np.stack([t, (np.sin(t / 7) * 0.5 + 0.5).astype(np.float32)], 1)
    for m in registry.SIMPLIFIERS:
        out = _core.simplify(k, method=m, epsilon=0.02)
        assert 2 <= len(out) < 100 or (m == "colinear" and len(out) == 100)
    with pytest.raises(ValueError, match="unknown simplifier"):
        _core.simplify(k, method="x", epsilon=0.1)
    with pytest.raises(ValueError, match="strictly increasing"):
        _core.simplify(k[::-1].copy(), method="bottom_up", epsilon=0.1)


def test_transfer_function_validation():
    with pytest.raises(pixelray.PixelrayError, match="no points|non-empty"):
        pixelray.TransferFunction.load({"points": []})
    tf = pixelray.TransferFunction.load("ct_bone")
    assert tf.core.range_max(0.0, 1.0)[3] == pytest.approx(0.9)


def test_type_stub_matches_the_compiled_module():
    """python/pixelray/_core.pyi describes pixelray._core exactly (mypy stubtest)."""
    import subprocess
    import sys
    from pathlib import Path

    r = subprocess.run([sys.executable, "-m", "mypy.stubtest", "pixelray._core"], capture_output=True, text=True,
                       cwd=Path(__file__).resolve().parents[1])
    assert r.returncode == 0, r.stdout + r.stderr


def test_render_into_an_existing_image_equals_a_fresh_render():
    import numpy as np
    from pixelray import _core
    from conftest import blobs

    vol = _core.Volume(blobs((16, 18, 20)) / 200.0, (1.0, 1.0, 1.0))
    r = _core.cast_view(vol, [0.3, -0.5, 0.8], None, image_px=24, tile_px=8)
    s = _core.ViewSample(r["mm"], ls_counts=r["ls_counts"], ls_knots=r["ls_knots"], tile_px=8, diameter=40.0)
    tf = _core.TransferFunction([(0, 0, 0, 0, 0), (0.5, 1, 0.5, 0.2, 0.6), (1, 1, 1, 1, 1)], density_scale=0.5)
    out = np.full((24, 24, 4), 7.0, np.float32)
    for mode in ("mip", "mop", "emission_absorption"):
        got = s.render(mode, tf, out=out)
        assert got is out
        assert np.array_equal(out, s.render(mode, tf)), mode
    with pytest.raises(ValueError, match="shape"):
        s.render("mip", tf, out=np.zeros((24, 24, 3), np.float32))
    with pytest.raises(ValueError, match="contiguous"):
        s.render("mip", tf, out=np.zeros((24, 48, 4), np.float32)[:, ::2])
    # Options by name, checked in the core; the levels are the sample's, not a render's.
    with pytest.raises(ValueError, match="unknown render option 'lmip_treshold'"):
        s.render("lmip", tf, lmip_treshold=0.3)
    with pytest.raises(ValueError, match="levels belong to the view sample"):
        s.render("mip", tf, levels=256)


def test_an_8_bit_image_is_the_float_render_rounded():
    """render(out=uint8) equals round(clip(float render) * 255), through the level-pair fast
    path of the MM modes (scalars on 256 levels) and the float path of the spline modes."""
    import numpy as np
    from pixelray import _core
    from conftest import blobs

    vol = _core.Volume(blobs((16, 18, 20)) / 200.0, (1.0, 1.0, 1.0))
    r = _core.cast_view(vol, [0.3, -0.5, 0.8], None, image_px=24, tile_px=8)
    q = lambda a: np.round(a * 255.0) / 255.0  # noqa: E731  (scalars on 8-bit levels)
    mm = q(r["mm"]).astype(np.float32)
    mm[r["mm"][..., 0] > r["mm"][..., 1]] = r["mm"][r["mm"][..., 0] > r["mm"][..., 1]]  # empty pixels stay empty
    knots = np.stack([r["ls_knots"][:, 0], q(r["ls_knots"][:, 1])], 1).astype(np.float32)
    tf = _core.TransferFunction([(0, 0, 0, 0, 0), (0.5, 1, 0.5, 0.2, 0.6), (1, 1, 1, 1, 1)], density_scale=0.5)
    for levels in (None, 256):
        s = _core.ViewSample(mm, ls_counts=r["ls_counts"], ls_knots=knots, tile_px=8, diameter=40.0, levels=levels)
        out = np.full((24, 24, 4), 3, np.uint8)
        for mode in registry.MODES:
            f = s.render(mode, tf)
            assert (f[..., 3] > 0).any(), mode
            got = s.render(mode, tf, out=out)
            assert got is out and got.dtype == np.uint8
            want = (np.clip(f, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
            assert np.array_equal(out, want), f"{mode} levels {levels}"
    # The level-pair path gives the direct queries' image.
    direct = _core.ViewSample(mm, tile_px=8, diameter=40.0)
    for mode in registry.MM_MODES:
        np.testing.assert_allclose(s.render(mode, tf), direct.render(mode, tf), atol=1e-6, err_msg=mode)
    with pytest.raises(ValueError, match="float32 or uint8"):
        s.render("mip", tf, out=np.zeros((24, 24, 4), np.float64))


def test_each_kind_of_core_error_is_its_own_class_raised_once(tmp_path, capsys):
    """A core error arrives as the class of its kind (a `PixelrayError` and a `ValueError`)
    with the core's sentence; the CLI prints it as it is."""
    from pixelray import errors
    from pixelray.cli import main
    cases = [
        (lambda: _core.camera([8, 8, 8], [1.0] * 3, [0.0, 0.0, 0.0], None, 32), errors.InvalidCameraError, "invalid camera"),
        (lambda: _core.TransferFunction([(0.5, 1, 1, 1, 1), (0.2, 1, 1, 1, 1)]), errors.InvalidTransferFunctionError, "invalid transfer function"),
        (lambda: _core.simplify(np.array([[0, 0], [1, 0.5], [2, 0]], np.float32), method="nope", epsilon=0.01), errors.InvalidParameterError, "unknown simplifier"),
        (lambda: _core.Volume(np.full((2, 2, 2), np.nan, np.float32), [1.0] * 3), errors.InvalidVolumeError, "invalid volume"),
    ]
    for call, cls, text in cases:
        with pytest.raises(cls, match=text) as e:
            call()
        assert isinstance(e.value, pixelray.PixelrayError) and isinstance(e.value, ValueError)
        assert str(e.value).count("invalid") == 1  # not wrapped again
    src = np.random.default_rng(0).random((12, 12, 12)).astype(np.float32)
    np.save(tmp_path / "v.npy", src)
    store = pixelray.build(str(tmp_path / "v.npy"), out=tmp_path / "s.pri", level=0, image_px=16, tile_px=8, progress=False)
    code = main(["render", str(store), "--view", "0", "--mode", "lmip", "--lmip-threshold", "2", "--out", str(tmp_path / "a.png")])
    err = capsys.readouterr().err
    assert code == 2 and err.strip() == "pixelray: error: invalid parameter: lmip threshold 2 must be in [0, 1]", err


def test_pixelray_simd_forces_the_scalar_path_and_it_renders_the_same_bits(tmp_path):
    """`PIXELRAY_SIMD=scalar` caps the core's loops at the scalar reference; a cast and every
    mode's render of a view then equal the default path's bit for bit. A bad level is an
    ImportError naming the variable."""
    import subprocess
    import sys
    script = (
        "import sys, numpy as np, pixelray\n"
        "from pixelray import _core, registry\n"
        "from pixelray.tf import TransferFunction\n"
        "rng = np.random.default_rng(3)\n"
        "vol = _core.Volume(rng.random((20, 18, 16)).astype(np.float32), [1.0, 1.2, 0.9])\n"
        "c = _core.cast_view(vol, [0.3, -0.5, 0.8], None, image_px=24, tile_px=8)\n"
        "s = _core.ViewSample(c['mm'], ls_counts=c['ls_counts'], ls_knots=c['ls_knots'], rls_counts=c['rls_counts'],\n"
        "                     rls_knots=c['rls_knots'], rls_run_start=c['rls_run_start'], tile_px=8, diameter=40.0, levels=256)\n"
        "tf = TransferFunction.load('ct_bone')\n"
        "out = {'simd': _core.simd(), 'ls': c['ls_knots']}\n"
        "for m in registry.MODES:\n"
        "    out[m] = s.render(m, tf.core)\n"
        "np.savez(sys.argv[1], **{k: np.asarray(v) for k, v in out.items()})\n")
    env = dict(os.environ)
    runs = {}
    for level in (None, "scalar"):
        e = {k: v for k, v in env.items() if k != "PIXELRAY_SIMD"}
        if level:
            e["PIXELRAY_SIMD"] = level
        f = tmp_path / f"{level}.npz"
        subprocess.run([sys.executable, "-c", script, str(f)], env=e, check=True)
        runs[level] = np.load(f)
    assert str(runs["scalar"]["simd"]) == "scalar"
    for k in runs[None].files:
        if k != "simd":
            assert np.array_equal(runs[None][k], runs["scalar"][k]), k
    bad = subprocess.run([sys.executable, "-c", "import pixelray._core"], env={**env, "PIXELRAY_SIMD": "sse"}, capture_output=True, text=True)
    assert bad.returncode != 0 and "PIXELRAY_SIMD" in bad.stderr and "scalar, avx2 or avx512" in bad.stderr
