"""Rendering any view, not only the view samples (seed ch. 5, §7.3.2, ch. 9), on the CPU reference.

Methods:

* `lsi`: the nearest samples' layered slab images (emission_absorption), warped to the view;
* `mm_slabs`: the nearest samples' layered MM slabs (mip, mop, minip), warped to the view;
* `ortho3_axis` / `ortho3_view`: the store's three orthogonal LS-PRIs (built with `--ortho3`),
  sliced along the closest volume axis or perpendicular to the view, in any mode.
"""

from __future__ import annotations

import json
import os
from collections import OrderedDict

import numpy as np

from . import _core
from .depth import DepthFunction
from ._vector import unit_vector
from .errors import CoreError, PixelrayError
from .registry import MM_MODES, MODES, RENDER
from .store import Store, View, open_store
from .tf import TransferFunction

METHODS = ("lsi", "mm_slabs", "ortho3_axis", "ortho3_view")
#: Slabs per sample and samples blended, as the web client (WARP in web/src/renderers/lsi.ts):
#: 32 slabs from the nearest sample gave the best warp error at half the level-3 spacing for the
#: texture memory in `make bench` (bench/RESULTS.md, "Views between the samples").
DEFAULT_SLABS = 32
DEFAULT_BLEND = 1


def shown(rgba: np.ndarray, mode: str) -> np.ndarray:
    """The displayed image, float RGB: premultiplied RGBA over the mode's background (what the
    off-sample errors are measured on; a MIP's alpha is only coverage)."""
    from .render import background

    return rgba[..., :3].astype(np.float64) + background(mode) * (1.0 - rgba[..., 3:4].astype(np.float64))


#: The standard views of oriented (medical) data: where the viewer stands, as the direction the
#: camera looks along and its up vector, in the patient's LPS frame. An anterior view faces the
#: patient (their left on the image's right), a superior one looks down from above the head.
STANDARD_VIEWS = {
    "anterior": ((0, 1, 0), (0, 0, 1)), "posterior": ((0, -1, 0), (0, 0, 1)),
    "left": ((-1, 0, 0), (0, 0, 1)), "right": ((1, 0, 0), (0, 0, 1)),
    "superior": ((0, 0, -1), (0, -1, 0)), "inferior": ((0, 0, 1), (0, -1, 0)),
}


def patient_letters(lps, least: float = 0.25) -> str:
    """The patient directions an LPS vector points to, largest first ("L", "PS" for an oblique
    one): a letter per component of at least `least` of its length. The web client's labels
    are the same (ui/overlay.ts `patientLetters`)."""
    v = np.asarray(lps, dtype=np.float64)
    n = float(np.linalg.norm(v)) or 1.0
    order = np.argsort(-np.abs(v), kind="stable")
    return "".join(("LPS"[i] if v[i] > 0 else "RAI"[i]) for i in order if abs(v[i]) >= least * n)


def default_method(store: Store, mode: str) -> str | None:
    """How a camera between the samples is rendered by default in `mode`: the orthogonal LS-PRIs
    where the store has them, else warped slabs (lsi for emission_absorption, MM slabs for the MM
    modes); None where neither can (another spline mode on a store without them)."""
    if store.has_ortho3:
        return "ortho3_view"
    return "lsi" if mode == "emission_absorption" else "mm_slabs" if mode in MM_MODES else None


def standard_view(store: Store, name: str) -> tuple[np.ndarray, np.ndarray, bool]:
    """The world direction and up vector of standard view `name` (`STANDARD_VIEWS`) of a store
    whose volume records its orientation, and whether the images must be mirrored: where the
    voxel axes map to the patient's with a reflection (det < 0), every view of the voxel grid
    is the mirror image of the anatomy, and the mirrored image is the true view."""
    if name not in STANDARD_VIEWS:
        raise PixelrayError(f"unknown view '{name}' (a view id, or one of {', '.join(STANDARD_VIEWS)}).")
    orient = store.volume.get("orientation")
    if not orient:
        raise PixelrayError(f"{store.path}: records no orientation (its source had no patient axes), so it has no {name} view; "
                            "pass --direction X,Y,Z.")
    to_patient = np.asarray(orient["axes"], dtype=np.float64).T  # columns: the voxel axes in LPS
    d, up = (np.linalg.solve(to_patient, np.asarray(v, dtype=np.float64)) for v in STANDARD_VIEWS[name])
    return unit_vector(d, "direction"), unit_vector(up, "up vector"), bool(np.linalg.det(to_patient) < 0)


def nearest_views(store: Store, direction, k: int = 1) -> list[tuple[View, float]]:
    """The `k` view samples closest in angle to `direction`, with their angles in degrees
    (`lsi::nearest_samples`, the client's choice too)."""
    d = unit_vector(direction, "direction")
    if not store.views:
        raise PixelrayError(f"{store.path}: has no views yet.")
    dirs = [list(map(float, v.direction)) for v in store.views]
    return [(store.views[i], float(a)) for i, a in _core.nearest_samples(dirs, list(d), int(k))]


def blend_weights(angles_deg: list[float]) -> list[float]:
    """Inverse-angle weights; samples the view sits on share all the weight (`lsi::blend_weights`)."""
    return list(_core.blend_weights([float(a) for a in angles_deg]))


#: How many samples' slabs a store keeps (most recently used first out last): enough for a
#: blend of three and the next sample a rotation reaches.
KEPT_SLABS = 4


def _slabs(view: View, method: str, mode: str, tf: TransferFunction, k: int, opts: dict) -> "_core.Slabs":
    """The view sample's slabs for `method`, kept on its store until what they depend on
    changes: slab images (`lsi`) until the TF, the integrator options or the slab count do, MM
    slabs (`mm_slabs`, no TF enters them) until the slab count does. So a rotation between
    samples costs only the warp. The store keeps the last `KEPT_SLABS` samples' slabs."""
    if method == "lsi":
        key: tuple = (k, json.dumps(tf.to_dict(), sort_keys=True), json.dumps(opts, sort_keys=True))
    else:
        key = (k,)
    kept: OrderedDict = view.store.__dict__.setdefault("_kept_slabs", OrderedDict())
    hit = kept.get((view.id, method))
    if hit is not None and hit[0] == key:
        kept.move_to_end((view.id, method))
        return hit[1]
    vol = view.store.volume
    s = _core.Slabs(view.sample(), dims=vol["dims"], spacing=vol["spacing"], direction=list(view.direction), up=list(view.up),
                    method=method, mode=mode, tf=tf.core, slabs=k, **opts)
    kept[(view.id, method)] = (key, s)
    kept.move_to_end((view.id, method))
    while len(kept) > KEPT_SLABS:
        kept.popitem(last=False)
    return s


def render_view(store: Store | str | os.PathLike, *, direction, up=None, method: str, mode: str, tf="grey_ramp",
                image_px: int | None = None, slabs: int = DEFAULT_SLABS, blend: int = DEFAULT_BLEND, step_vox: float = 0.5,
                depth=None, lmip_threshold: float = RENDER["lmip_threshold"], lmip_prominence: float = RENDER["lmip_prominence"],
                integrator: str = RENDER["integrator"], samples: list[int] | None = None,
                exact_scalars: bool = RENDER["exact_scalars"]) -> np.ndarray:
    """Premultiplied RGBA `(N, N, 4)` float32 of the orthographic camera looking along
    `direction` (into the volume; `up` optional) by `method` (see the module docstring).
    `samples`: the view ids a warp reads (default: the `blend` nearest). The samples' slabs
    are kept on the store (`_slabs`): a new direction with the same TF only warps.
    `exact_scalars`: MM slabs of a 16-bit store classified on its stored scalars, not on 256
    levels (docs/render-modes.md)."""
    if method not in METHODS:
        raise PixelrayError(f"unknown method '{method}' (expected one of {', '.join(METHODS)}).")
    if mode not in MODES:
        raise PixelrayError(f"unknown mode '{mode}' (expected one of {', '.join(MODES)}).")
    st = store if isinstance(store, Store) else open_store(store)
    d = unit_vector(direction, "direction")
    u = None if up is None else list(unit_vector(up, "up vector"))
    n = int(st.image_px if image_px is None else image_px)
    if not (8 <= n <= 8192):
        raise PixelrayError(f"image size {n} px must be 8..8192.")
    t = TransferFunction.load(tf)
    dep = DepthFunction.load(depth)
    opts = {"depth_kind": dep.kind, "depth_params": list(dep.params), "lmip_threshold": float(lmip_threshold),
            "lmip_prominence": float(lmip_prominence), "integrator": integrator, "exact_scalars": bool(exact_scalars)}
    vol = st.volume
    try:
        if method.startswith("ortho3"):
            return st.ortho3.render(direction=list(d), up=u, image_px=n, slicing=method.split("_")[1], mode=mode, tf=t.core,
                                    step_vox=float(step_vox), **opts)
        if method == "lsi" and mode != "emission_absorption":
            raise PixelrayError(f"layered slab images render emission_absorption, not {mode}; use ortho3_axis or ortho3_view.")
        if method == "mm_slabs" and mode not in MM_MODES:
            raise PixelrayError(f"MM slabs render {', '.join(MM_MODES)}, not {mode}; use lsi or an ortho3 method.")
        if not (1 <= blend <= 3):
            raise PixelrayError(f"blend {blend} must be 1, 2 or 3 samples.")
        if samples is not None:
            near = [(st.view(int(i)), float(np.degrees(np.arccos(np.clip(np.dot(st.view(int(i)).direction, d), -1, 1))))) for i in samples]
        else:
            near = nearest_views(st, d, blend)
        weights = blend_weights([a for _, a in near])
        sources = [(_slabs(v, method, mode, t, int(slabs), opts), w) for (v, _), w in zip(near, weights) if w > 0]
        return _core.warp_slabs(sources, dims=vol["dims"], spacing=vol["spacing"], direction=list(d), up=u, image_px=n, mode=mode,
                                tf=t.core, **opts)
    except CoreError:
        raise  # the core's sentence, as it is
    except ValueError as e:
        raise PixelrayError(f"render: {e}.") from e
