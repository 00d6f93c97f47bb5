import numpy as np
import pytest

import pixelray
from pixelray import _core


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
    for m in ("bottom_up", "bottom_up_ordered", "lokovic_veach", "srivastava", "colinear", "min_knots"):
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
