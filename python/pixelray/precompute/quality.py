"""A build's quality target: the LS-PRI error threshold ε chosen, view by view, so that
emission–absorption images under the reference transfer functions stay at or above a PSNR
target against the fine-step oracle (docs/cli.md, "Quality target").

The calibration renders each stored view at low resolution, of the volume's central crop (at
most `CROP` points per axis), two ways: a stand-in for the fine-step oracle (`reference_images`),
and the build's own cast at its step, simplified at a candidate ε, quantised as the store
quantises it and rendered as a store's view sample is (on its codes' levels, with the default
integrator). A stored view that also serves its antipode (store format 3) is rendered from both
sides, its spline reversed as a reader reverses it. Each ray keeps its full-resolution profile
along its depth, so the per-pixel error (and so the PSNR) does not depend on the pixel count in
expectation; the crop bounds the calibration's cost on a volume of any size. A view's ε is the largest whose worst image under the worst
reference TF still meets the target plus `MARGIN`: the first view's is searched by bisection on
a log scale over [LOWEST, HIGHEST], every other one from the first view's (`_largest`), so the
other views are searched at once on the machine's cores and the result does not depend on how
many there are. The step's own error does not shrink with ε: where even `LOWEST` misses the
target, `LOWEST` is used and the calibration says so (`met: false`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .. import _core
from ..registry import DEFAULT_QUALITY_DB
from ..store.format import Quantiser, knot_step_for, pair_antipodes
from ..tf import PRESETS, TransferFunction

#: The default target (dB) is `registry.DEFAULT_QUALITY_DB`; the PSNR is of RGB in [0, 1] over the whole image.
#: ε is searched in [LOWEST, HIGHEST] (normalised scalar units).
LOWEST, HIGHEST = 0.0025, 0.1
#: Bisection steps of the first view: its ε is within a factor (HIGHEST / LOWEST) ** (1 / 2 ** STEPS) ≈ 1.06 of the best.
STEPS = 6
#: Another view's search starts at the first view's ε, moves by `WARM` until the target
#: is bracketed, then bisects `WARM_STEPS` times: within WARM ** (1 / 2 ** WARM_STEPS) ≈ 1.06.
WARM, WARM_STEPS = 1.25, 2
#: The calibration's image size and the crop's edge.
IMAGE_PX, CROP = 64, 256
#: dB above the target the calibration views must reach: the build's views are other rays (at 48²..192²
#: the same views scored up to 0.8 dB apart on a 64³ simulation).
MARGIN = 1.0
#: The reference's step in voxels and the ε its splines are simplified at (see `reference_images`).
REFERENCE_STEP, REFERENCE_EPSILON = 0.1, 0.0005


@dataclass(frozen=True)
class CalibrationView:
    """A stored view to calibrate: its id, camera direction and up, and whether it also serves
    its antipode."""

    view_id: int
    direction: tuple[float, float, float]
    up: tuple[float, float, float]
    antipode: bool = False


@dataclass(frozen=True)
class Calibration:
    """What the calibration chose and saw (recorded in the store's `build.calibration`)."""

    quality_db: float
    #: The smallest view's ε: the store's own (its knot step, on-demand views, ortho3).
    epsilon: float
    #: Every view met the target (plus the margin) at its ε.
    met: bool
    #: The worst view's PSNR under each reference TF, each view at its own ε.
    psnr_db: dict[str, float]
    views: int
    image_px: int
    crop: list[int]
    tfs: list[str]
    #: Each stored view's ε, by view id.
    view_epsilon: dict[int, float] = field(default_factory=dict)

    def to_attrs(self) -> dict[str, Any]:
        d = asdict(self)
        # JSON object keys are strings.
        d["view_epsilon"] = {str(k): v for k, v in self.view_epsilon.items()}
        return d


def view_epsilons(record: dict | None) -> dict[int, float]:
    """A store's per-view ε from its calibration record (empty where the build was given an ε,
    or its calibration predates per-view ε: every view then has the build's `epsilon`)."""
    if not isinstance(record, dict) or not isinstance(record.get("view_epsilon"), dict):
        return {}
    return {int(k): float(v) for k, v in record["view_epsilon"].items()}


#: A view between the stored ones (on demand) takes the smallest ε of the stored views within
#: this many times the view sphere's largest edge angle (either way along the axis: a stored
#: view was calibrated from both sides).
NEIGHBOURS = 1.5


def neighbour_epsilon(direction: Sequence[float], views: Sequence[dict], record: dict | None, edge_deg: float) -> float | None:
    """The ε of a view in `direction` that is not one of the store's (`views`: its view table,
    `record`: its calibration): the smallest of the stored views within `NEIGHBOURS` ×
    `edge_deg` of it, or of the antipodes they serve. None where the store has one ε, or no
    stored view is that close. At level 2 of lidc_chest_ct (512²), the level-2 views' own ε
    against this rule applied to the level-1 views alone: never larger, 0.85 of it on average."""
    own = view_epsilons(record)
    if not own:
        return None
    d = np.asarray(direction, np.float64)
    d /= np.linalg.norm(d)
    near = math.cos(math.radians(NEIGHBOURS * edge_deg))
    close = [own[int(v["id"])] for v in views if int(v["id"]) in own and abs(float(np.dot(v["direction"], d))) >= near]
    return min(close) if close else None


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


def level0_views(base: str = "icosahedron") -> list[CalibrationView]:
    """The stored level-0 views of `base` (one of each antipodal pair), for a calibration
    without a store's view table."""
    dirs = _core.view_sphere(base, 0)[0]
    table = []
    for i, v in enumerate(dirs):
        cam = _core.camera([2, 2, 2], [1.0, 1.0, 1.0], [-float(c) for c in v], None, IMAGE_PX)
        table.append({"id": i, "direction": list(cam["direction"]), "up": list(cam["up"])})
    pair_antipodes(table)
    served = {int(v["antipode_of"]) for v in table if "antipode_of" in v}
    return [CalibrationView(int(v["id"]), tuple(v["direction"]), tuple(v["up"]), int(v["id"]) in served) for v in table if "antipode_of" not in v]


def _sample(mm: np.ndarray, counts: np.ndarray, knots: np.ndarray, tile_px: int, cam: dict[str, Any], antipode: bool,
            levels: int | None = None) -> Any:
    """The view sample of a cast, or of its antipode (the image mirrored, each spline reversed);
    `levels`: its scalars' code count, as a store's view sample has (its renderers' fast paths)."""
    depth = 2 * cam["radius"]
    if antipode:
        counts, knots = _core.antipode_ls(np.ascontiguousarray(counts, np.uint32), knots, tile_px=tile_px, depth=depth)
        mm = np.ascontiguousarray(mm[:, ::-1])
    return _core.ViewSample(mm, ls_counts=counts, ls_knots=knots, tile_px=tile_px, diameter=depth, levels=levels)


def reference_images(vol: Any, cam: dict[str, Any], tfs: dict[str, TransferFunction], image_px: int,
                     antipode: bool = False) -> dict[str, np.ndarray] | tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The calibration's stand-in for the fine-step oracle: the build's cast at `REFERENCE_STEP`,
    simplified at `REFERENCE_EPSILON` (a twentieth of the smallest ε searched), pre-integrated.
    It agrees with the float64 oracle at step 0.1 to 60 dB or more under every preset
    (tests/test_quality.py), and takes a fraction of its time, since one cast serves every TF.
    Its splines hold 3–15× fewer knots than the cast's with every knot kept (ε = 0), whose images
    they match to 80 dB or more on CT and simulation views. With `antipode`, the images of the
    view and of its antipode (the same cast, reversed)."""
    r = _core.cast_view(vol, list(cam["direction"]), list(cam["up"]), image_px=image_px, step_vox=REFERENCE_STEP, epsilon=REFERENCE_EPSILON,
                        rls=False, peaks=False, pin_extrema=False, tile_px=64)
    sides = [_sample(r["mm"], r["ls_counts"], r["ls_knots"], 64, cam, a) for a in ((False, True) if antipode else (False,))]
    imgs = tuple({name: vs.render("emission_absorption", tf.core) for name, tf in tfs.items()} for vs in sides)
    return imgs if antipode else imgs[0]


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a[..., :3].astype(np.float64) - b[..., :3]) ** 2))
    return 10.0 * math.log10(1.0 / max(mse, 1e-20))


class _View:
    """One view's camera on the crop and the oracle's images under each reference TF, of the
    view and, where it serves its antipode, of that one."""

    def __init__(self, vol: Any, view: CalibrationView, tfs: dict[str, TransferFunction], image_px: int):
        self.vol, self.view, self.tfs, self.image_px = vol, view, tfs, image_px
        self.cam = vol.camera(list(view.direction), list(view.up), image_px)
        refs = reference_images(vol, self.cam, tfs, image_px, antipode=view.antipode)
        self.refs = list(refs) if view.antipode else [refs]

    def worst(self, epsilon: float, cast: dict[str, Any], quant: Quantiser) -> dict[str, float]:
        """The worst side's PSNR under each TF with the build's cast at `epsilon`."""
        c, tile_px = self.cam, int(cast["tile_px"])
        r = _core.cast_view(self.vol, list(c["direction"]), list(c["up"]), **{**cast, "image_px": self.image_px, "epsilon": epsilon, "rls": False})
        counts = r["ls_counts"].astype(np.uint32)
        in_order = np.ascontiguousarray(counts.ravel()[_core.tile_order(self.image_px, tile_px)])
        k = r["ls_knots"]
        # The knot scalars rounded as the store will round them at this ε.
        kq = quant.with_knot_step(knot_step_for(quant.scalar_bits, epsilon))
        knots = quant.decode_knots(quant.encode_t(k[:, 0], in_order), kq.encode_knot_s(k[:, 1]), in_order)
        out = {name: math.inf for name in self.tfs}
        for side, refs in enumerate(self.refs):
            vs = _sample(r["mm"], counts, knots, tile_px, c, side == 1, 1 << quant.scalar_bits)
            for name, tf in self.tfs.items():
                out[name] = min(out[name], _psnr(vs.render("emission_absorption", tf.core), refs[name]))
        return out


def _largest(meets: Callable[[float], bool], start: float | None) -> float:
    """The largest log ε in [log LOWEST, log HIGHEST] that `meets` the target (to the search's
    precision); log LOWEST where none does. `start`: the first view's log ε, else None (this is
    the first view)."""
    lo_end, hi_end = math.log(LOWEST), math.log(HIGHEST)
    if start is None:
        if meets(hi_end):
            return hi_end
        if not meets(lo_end):
            return lo_end
        lo, hi, steps = lo_end, hi_end, STEPS
    else:
        step = math.log(WARM)
        lo = hi = min(max(start, lo_end), hi_end)
        if meets(lo):
            # Up until a miss (or the top, which then meets).
            while True:
                if lo >= hi_end:
                    return hi_end
                hi = min(lo + step, hi_end)
                if not meets(hi):
                    break
                lo = hi
        else:
            # Down until a hit (or the bottom, which is then taken unmet).
            while True:
                if hi <= lo_end:
                    return lo_end
                lo = max(hi - step, lo_end)
                if meets(lo):
                    break
                hi = lo
        steps = WARM_STEPS
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if meets(mid) else (lo, mid)
    return lo


def calibrate(data: np.ndarray, spacing: tuple[float, float, float], *, quality_db: float, cast: dict[str, Any], quant: Quantiser,
              tfs: tuple[str, ...] = PRESETS, image_px: int = IMAGE_PX, views: Sequence[CalibrationView] | None = None,
              on_view: Callable[[], None] | None = None) -> Calibration:
    """Choose each of `views`' ε (default `level0_views()`) for the normalised volume `data`
    (z, y, x; already cropped) so that the build's cast with `cast` options, quantised by
    `quant`, meets `quality_db` (see the module doc). `on_view` is called after each view."""
    loaded = {name: TransferFunction.load(name) for name in tfs}
    vol = _core.Volume(np.ascontiguousarray(data, np.float32), spacing)
    need = quality_db + MARGIN

    def search(view: CalibrationView, start: float | None) -> tuple[float, float, dict[str, float]]:
        """The view's largest log ε that meets the target, its ε, and its PSNR per TF there."""
        v = _View(vol, view, loaded, image_px)
        seen: dict[float, dict[str, float]] = {}

        def meets(log_eps: float) -> bool:
            e = round(math.exp(log_eps), 6)
            if e not in seen:
                seen[e] = v.worst(e, cast, quant)
            return min(seen[e].values()) >= need

        best = _largest(meets, start)
        eps = round(math.exp(best), 6)
        meets(best)
        if on_view is not None:
            on_view()
        return best, eps, seen[eps]

    todo = list(level0_views() if views is None else views)
    found: list[tuple[float, float, dict[str, float]]] = []
    if todo:
        first = search(todo[0], None)
        # The others from the first's ε, on the cores (the casts and renders release the GIL).
        with ThreadPoolExecutor(max_workers=max(1, min(os.cpu_count() or 1, len(todo) - 1))) as pool:
            found = [first] + list(pool.map(lambda view: search(view, first[0]), todo[1:]))
    chosen = {view.view_id: eps for view, (_, eps, _) in zip(todo, found)}
    met = all(min(psnr.values()) >= need for _, _, psnr in found)
    worst = {name: min((psnr[name] for _, _, psnr in found), default=math.inf) for name in tfs}
    crop = [int(n) for n in data.shape[::-1]]
    return Calibration(float(quality_db), min(chosen.values(), default=LOWEST), bool(met and chosen),
                       {k: round(float(x), 2) for k, x in worst.items()} if chosen else {}, len(chosen), image_px, crop, list(tfs), chosen)
