"""A build's quality target: the LS-PRI error threshold ε chosen so that emission–absorption
images under the reference transfer functions stay at or above a PSNR target against the
fine-step oracle (docs/cli.md, "Quality target").

The calibration renders a few low-resolution views of the volume (a central crop of at most
`CROP` points per axis) two ways: a stand-in for the fine-step oracle (`reference_images`), and the build's own cast at
its step, simplified at a candidate ε, quantised as the store quantises it and rendered with
the default integrator. Each ray keeps its full-resolution profile along its depth, so the
per-pixel error (and so the PSNR) does not depend on the pixel count in expectation; the crop bounds the
calibration's cost on a volume of any size. ε is searched by bisection on a log scale; the
largest ε whose worst view under the worst reference TF still meets the target plus `MARGIN`
wins. The step's own error does not shrink with ε: where even `LOWEST` misses the target,
`LOWEST` is used and the calibration says so (`met: false`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .. import _core
from ..registry import DEFAULT_QUALITY_DB
from ..store.format import Quantiser, knot_step_for
from ..tf import PRESETS, TransferFunction

#: The default target (dB) is `registry.DEFAULT_QUALITY_DB`; the PSNR is of RGB in [0, 1] over the whole image.
#: ε is searched in [LOWEST, HIGHEST] (normalised scalar units).
LOWEST, HIGHEST = 0.0025, 0.1
#: Bisection steps: the chosen ε is within a factor (HIGHEST / LOWEST) ** (1 / 2 ** STEPS) ≈ 1.06 of the best.
STEPS = 6
#: The calibration's views (the first level-0 views), their size and the crop's edge.
VIEWS, IMAGE_PX, CROP = 6, 64, 256
#: dB above the target the calibration views must reach: the build's views are other rays (at 48²..192²
#: the same views scored up to 0.8 dB apart on a 64³ simulation).
MARGIN = 1.0
#: The reference's step in voxels (see `reference_images`).
REFERENCE_STEP = 0.1


@dataclass(frozen=True)
class Calibration:
    """What the calibration chose and saw (recorded in the store's `build.calibration`)."""

    quality_db: float
    epsilon: float
    met: bool
    #: The worst view's PSNR under each reference TF at the chosen ε.
    psnr_db: dict[str, float]
    views: int
    image_px: int
    crop: list[int]
    tfs: list[str]

    def to_attrs(self) -> dict[str, Any]:
        return asdict(self)


def parse_quality(text: str | float) -> float:
    """`45`, `45dB` or `45 dB` as a float in dB; ValueError otherwise."""
    s = str(text).strip()
    if s.lower().endswith("db"):
        s = s[:-2].strip()
    q = float(s)
    if not (20.0 <= q <= 90.0):
        raise ValueError(f"quality {text} must be 20..90 dB")
    return q


def central_crop(shape: tuple[int, int, int], edge: int = CROP) -> tuple[tuple[int, int], ...]:
    """The `(lo, hi)` point ranges (z, y, x) of the central crop of at most `edge` points per axis."""
    out = []
    for n in shape:
        m = min(n, edge)
        lo = (n - m) // 2
        out.append((lo, lo + m))
    return tuple(out)


def reference_images(vol: Any, cam: dict[str, Any], tfs: dict[str, TransferFunction], image_px: int) -> dict[str, np.ndarray]:
    """The calibration's stand-in for the fine-step oracle: the build's cast at `REFERENCE_STEP`
    with every knot kept (ε = 0), pre-integrated. It agrees with the float64 oracle at step 0.1
    to 75 dB or more under every preset (tests/test_quality.py checks 60 dB) and takes half
    its time, since one cast serves every TF."""
    r = _core.cast_view(vol, list(cam["direction"]), list(cam["up"]), image_px=image_px, step_vox=REFERENCE_STEP, epsilon=0.0,
                        rls=False, peaks=False, pin_extrema=False, tile_px=64)
    vs = _core.ViewSample(r["mm"], ls_counts=r["ls_counts"], ls_knots=r["ls_knots"], tile_px=64, diameter=2 * cam["radius"])
    return {name: vs.render("emission_absorption", tf.core) for name, tf in tfs.items()}


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a[..., :3].astype(np.float64) - b[..., :3]) ** 2))
    return 10.0 * math.log10(1.0 / max(mse, 1e-20))


class _Views:
    """The calibration's cameras and the oracle's images under each reference TF."""

    def __init__(self, data: np.ndarray, spacing: tuple[float, float, float], tfs: dict[str, TransferFunction], image_px: int, views: int):
        self.vol = _core.Volume(np.ascontiguousarray(data, np.float32), spacing)
        dirs = _core.view_sphere("icosahedron", 0)[0][:views]
        self.cams = [self.vol.camera([-float(c) for c in v], None, image_px) for v in dirs]
        self.tfs = tfs
        self.image_px = image_px
        self.refs: dict[str, list[np.ndarray]] = {name: [] for name in tfs}
        for c in self.cams:
            for name, img in reference_images(self.vol, c, tfs, image_px).items():
                self.refs[name].append(img)

    def worst(self, epsilon: float, cast: dict[str, Any], quant: Quantiser) -> dict[str, float]:
        """The worst view's PSNR under each TF with the build's cast at `epsilon`."""
        out = {name: math.inf for name in self.tfs}
        order = _core.tile_order(self.image_px, int(cast["tile_px"]))
        # The knot scalars rounded as the store will round them at this ε.
        kq = quant.with_knot_step(knot_step_for(quant.scalar_bits, epsilon))
        for j, c in enumerate(self.cams):
            r = _core.cast_view(self.vol, list(c["direction"]), list(c["up"]), **{**cast, "image_px": self.image_px, "epsilon": epsilon, "rls": False})
            counts = r["ls_counts"].astype(np.uint32)
            in_order = np.ascontiguousarray(counts.ravel()[order])
            k = r["ls_knots"]
            knots = quant.decode_knots(quant.encode_t(k[:, 0], in_order), kq.encode_knot_s(k[:, 1]), in_order)
            vs = _core.ViewSample(r["mm"], ls_counts=counts, ls_knots=knots, tile_px=int(cast["tile_px"]), diameter=2 * c["radius"])
            for name, tf in self.tfs.items():
                out[name] = min(out[name], _psnr(vs.render("emission_absorption", tf.core), self.refs[name][j]))
        return out


def calibrate(data: np.ndarray, spacing: tuple[float, float, float], *, quality_db: float, cast: dict[str, Any], quant: Quantiser,
              tfs: tuple[str, ...] = PRESETS, image_px: int = IMAGE_PX, views: int = VIEWS) -> Calibration:
    """Choose ε for the normalised volume `data` (z, y, x; already cropped) so that the build's
    cast with `cast` options, quantised by `quant`, meets `quality_db` (see the module doc)."""
    loaded = {name: TransferFunction.load(name) for name in tfs}
    v = _Views(data, spacing, loaded, image_px, views)
    need = quality_db + MARGIN
    lo, hi = math.log(LOWEST), math.log(HIGHEST)
    seen: dict[float, dict[str, float]] = {}

    def meets(log_eps: float) -> bool:
        e = round(math.exp(log_eps), 6)
        if e not in seen:
            seen[e] = v.worst(e, cast, quant)
        return min(seen[e].values()) >= need

    if meets(hi):
        best = hi
    elif not meets(lo):
        best = lo
    else:
        for _ in range(STEPS):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if meets(mid) else (lo, mid)
        best = lo
    eps = round(math.exp(best), 6)
    met = min(seen[eps].values()) >= need
    crop = [int(n) for n in data.shape[::-1]]
    return Calibration(float(quality_db), eps, bool(met), {k: round(float(x), 2) for k, x in seen[eps].items()}, len(v.cams), image_px, crop, list(tfs))
