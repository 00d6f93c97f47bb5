"""Renders from stores against the brute-force oracle, and the ε = 0 identity."""

import numpy as np
import pytest

import pixelray
from pixelray import _core
from pixelray.tf import TransferFunction
from pixelray.volume_io import load_normalised

from conftest import real_volume


def oracle(src, view, n, mode, tf):
    data = load_normalised(src)
    return _core.oracle_render(data, src.spacing, list(view.direction), list(view.up), image_px=n, mode=mode,
                               tf_points=list(tf.points), density_scale=tf.density_scale, step_vox=0.05, tie=tf.tie)


def psnr(a, b):
    mse = np.mean((a[..., :3] - b[..., :3]) ** 2)
    return 10 * np.log10(1 / max(mse, 1e-20))


@pytest.mark.parametrize("kind,tf", [("ct", "ct_bone"), ("mri", "grey_ramp"), ("sim", "grey_ramp")])
def test_real_volumes_against_the_oracle(tmp_path, kind, tf):
    src = real_volume(kind)
    n = 48
    st = pixelray.open_store(pixelray.build(src, out=tmp_path / "s.pri", level=0, image_px=n, epsilon=0.005, progress=False))
    t = TransferFunction.load(tf)
    for vid in (0, 7):
        v = st.view(vid)
        mip = pixelray.render(st, v, mode="mip", tf=t)
        err = np.abs(mip[..., 0] - oracle(src, v, n, "mip", t)[..., 0])
        assert np.percentile(err, 99) <= 2 / 255, f"{kind} view {vid}: MIP p99 {np.percentile(err, 99) * 255:.2f}/255"
        ea = pixelray.render(st, v, mode="emission_absorption", tf=t)
        p = psnr(ea, oracle(src, v, n, "emission_absorption", t))
        assert p >= 40, f"{kind} view {vid}: emission_absorption {p:.1f} dB"
        mop = pixelray.render(st, v, mode="mop", tf=t)
        assert psnr(mop, oracle(src, v, n, "mop", t)) >= 30


def test_epsilon_zero_equals_direct_evaluation_over_the_stored_knots(blob_npy, tmp_path):
    """At ε = 0 a render equals a direct evaluation over the same knots (float rounding)."""
    st = pixelray.open_store(pixelray.build(blob_npy, out=tmp_path / "s.pri", level=0, image_px=24, epsilon=0.0, tile_px=8, progress=False))
    t = TransferFunction.load({"points": [[0, 0, 0, 0, 0], [0.4, 1, 0.2, 0.1, 0.3], [1, 1, 1, 1, 0.8]], "density_scale": 0.3, "table_size": 256})
    table = np.array(t.core.eval(list(np.linspace(0, 1, 256, dtype=np.float32))), dtype=np.float64)
    v = st.view(3)
    counts, _ = v.ls()
    # The stored scalars as they are (a float volume gives a 16-bit store, which renders on
    # 256 levels by default; test_scalar_levels.py bounds that).
    ea = pixelray.render(st, v, mode="emission_absorption", tf=t, integrator="exact", exact_scalars=True)
    mip = pixelray.render(st, v, mode="mip", tf=t, exact_scalars=True)
    mm = v.mm()

    def sample(s):
        x = np.clip(s, 0, 1) * 255
        i = min(int(x), 254)
        w = x - i
        return table[i] + (table[i + 1] - table[i]) * w

    checked = 0
    for iy in range(0, 24, 3):
        for ix in range(0, 24, 3):
            k = v.pixel_knots(ix, iy).astype(np.float64)
            if len(k) == 0:
                assert ea[iy, ix].tolist() == [0, 0, 0, 0]
                continue
            # The MM pair bounds the knots; MIP is the TF's opacity maximum over it (densely,
            # plus the table entries inside, where a piecewise-linear maximum can sit).
            lo, hi = mm[iy, ix]
            assert lo <= k[:, 1].min() + 1e-6 and hi >= k[:, 1].max() - 1e-6
            cand = np.concatenate([np.linspace(lo, hi, 2001), [e / 255 for e in range(256) if lo <= e / 255 <= hi]])
            direct_mip = max(sample(x)[3] for x in cand)
            assert abs(mip[iy, ix, 0] - direct_mip) < 1e-5
            # Direct emission–absorption with the same substep rule, in float64.
            c, tr = np.zeros(3), 1.0
            for (t0, s0), (t1, s1) in zip(k[:-1], k[1:]):
                ss = np.linspace(min(s0, s1), max(s0, s1), 64)
                kmax = t.density_scale * max(sample(x)[3] for x in ss)
                if kmax <= 0:
                    continue
                nsub = int(max(1, np.ceil(abs(s1 - s0) * 255), np.ceil(kmax * (t1 - t0) / 0.05)))
                dl = (t1 - t0) / nsub
                for j in range(nsub):
                    rgba = sample(s0 + (s1 - s0) * (j + 0.5) / nsub)
                    a = 1 - np.exp(-rgba[3] * t.density_scale * dl)
                    c += tr * a * rgba[:3]
                    tr *= 1 - a
            np.testing.assert_allclose(ea[iy, ix, :3], c, atol=2e-5)
            assert abs(ea[iy, ix, 3] - (1 - tr)) < 2e-5
            checked += 1
    assert checked > 10
