"""Rendering a view sample from a store on the CPU reference, and writing PNGs."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from . import _atomic, _core
from .errors import PixelrayError
from .store import Store, View, open_store
from .tf import TransferFunction

MM_MODES = ("mip", "mop")
LS_MODES = ("emission_absorption",)
MODES = MM_MODES + LS_MODES


def render(store: Store | str | os.PathLike, view: View | int, *, mode: str, tf="grey_ramp") -> np.ndarray:
    """Premultiplied RGBA `(N, N, 4)` float32 of `view` in `mode` with transfer function `tf`
    (a preset name, a JSON path, a dict or a `TransferFunction`)."""
    if mode not in MODES:
        raise PixelrayError(f"unknown mode '{mode}' (expected one of {', '.join(MODES)}).")
    st = store if isinstance(store, Store) else open_store(store)
    v = view if isinstance(view, View) else st.view(int(view))
    t = TransferFunction.load(tf)
    if mode in MM_MODES:
        return _core.render_view(mode, t.core, mm=v.mm())
    counts, knots = v.ls()
    return _core.render_view(mode, t.core, ls_counts=counts, ls_knots=knots, tile_px=st.tile_px)


def to_rgb8(rgba: np.ndarray) -> np.ndarray:
    """Premultiplied RGBA over black as 8-bit RGB."""
    return (np.clip(rgba[..., :3], 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def write_png(path: str | os.PathLike, rgba: np.ndarray) -> Path:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(to_rgb8(rgba), "RGB").save(buf, format="PNG")
    _atomic.write_bytes(path, buf.getvalue())
    return Path(path)
