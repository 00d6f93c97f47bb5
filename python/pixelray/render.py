"""Rendering a view sample from a store on the CPU reference, and writing PNGs."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from . import _atomic
from .errors import PixelrayError
from .store import Store, View, open_store
from .depth import DepthFunction
from .tf import TransferFunction

from .registry import INTEGRATORS, LS_MODES, MM_MODES, MODES, RENDER, TF_FORMS

__all__ = ["INTEGRATORS", "LS_MODES", "MM_MODES", "MODES", "background", "render", "to_rgb8", "write_png"]


def render(store: Store | str | os.PathLike, view: View | int, *, mode: str, tf="grey_ramp", depth=None,
           lmip_threshold: float = RENDER["lmip_threshold"], lmip_prominence: float = RENDER["lmip_prominence"],
           integrator: str = RENDER["integrator"], dsmip_tf: str = RENDER["dsmip_tf"], use_rls: bool = RENDER["use_rls"],
           preint_px: int = RENDER["preint_px"], preint_length: float | None = None,
           exact_scalars: bool = RENDER["exact_scalars"]) -> np.ndarray:
    """Premultiplied RGBA `(N, N, 4)` float32 of `view` in `mode` with transfer function `tf`
    (a preset name, a JSON path, a dict or a `TransferFunction`). `depth` (dsmip modes) is a
    depth-function preset, JSON path or dict; `integrator` picks how emission_absorption
    integrates a segment; `dsmip_tf` is `knots` (T_lin, exact) or `table` (T_const). lmip ends
    its search where the intensity falls `lmip_prominence` below its running peak (0: where it
    stops rising). A 16-bit store renders on 256 scalar levels (each scalar moved by at most
    1/510 of the value range, docs/render-modes.md) unless `exact_scalars`."""
    if mode not in MODES:
        raise PixelrayError(f"unknown mode '{mode}' (expected one of {', '.join(MODES)}).")
    if integrator not in INTEGRATORS:
        raise PixelrayError(f"unknown integrator '{integrator}' (expected one of {', '.join(INTEGRATORS)}).")
    if dsmip_tf not in TF_FORMS:
        raise PixelrayError(f"unknown dsmip TF form '{dsmip_tf}' (expected {' or '.join(TF_FORMS)}).")
    st = store if isinstance(store, Store) else open_store(store)
    v = view if isinstance(view, View) else st.view(int(view))
    t = TransferFunction.load(tf)
    d = DepthFunction.load(depth)
    sample = v.sample(splines=mode in LS_MODES)
    # A bad setting is the core's `InvalidParameterError` (a `PixelrayError`), raised as it is.
    return sample.render(mode, t.core, depth_kind=d.kind, depth_params=list(d.params), lmip_threshold=float(lmip_threshold),
                         lmip_prominence=float(lmip_prominence), integrator=integrator, dsmip_tf=dsmip_tf, use_rls=use_rls, preint_px=preint_px,
                         preint_length=preint_length, exact_scalars=exact_scalars)


def background(mode: str) -> float:
    """The background a mode's image is shown over: white for absorption (I0 = 1), else black."""
    return 1.0 if mode == "absorption" else 0.0


def to_rgb8(rgba: np.ndarray, bg: float = 0.0) -> np.ndarray:
    """Premultiplied RGBA over a grey background `bg` (0 black, 1 white) as 8-bit RGB."""
    rgb = rgba[..., :3] + bg * (1.0 - rgba[..., 3:4])
    return (np.clip(rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def png_bytes(rgba: np.ndarray, bg: float = 0.0) -> bytes:
    """Premultiplied RGBA over a grey background `bg` as an 8-bit RGB PNG file's bytes."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(to_rgb8(rgba, bg), "RGB").save(buf, format="PNG")
    return buf.getvalue()


def write_png(path: str | os.PathLike, rgba: np.ndarray, bg: float = 0.0) -> Path:
    _atomic.write_bytes(path, png_bytes(rgba, bg))
    return Path(path)
