"""pixelray: explore volume data too large to download.

Public API (numpy in and out)::

    vol = pixelray.open_volume("ct.nrrd")
    pixelray.build(vol, out="ct.pri", level=2, image_px=512, quality_db=45)
    store = pixelray.open_store("ct.pri")
    view = store.views[0]          # .camera, .mm(), .ls(), .rls()
    rgba = pixelray.render(store, view, mode="emission_absorption", tf="ct_bone")
    # any view: warped slabs of the nearest samples, or the three orthogonal LS-PRIs
    rgba = pixelray.render_view(store, direction=(0.2, -1, 0.3), method="lsi", mode="emission_absorption", tf="ct_bone")
"""

from . import _core
from .errors import PixelrayError
from .precompute import build
from .offsample import METHODS, render_view
from .render import MODES, render, write_png
from .store import Store, View, open_store
from .tf import PRESETS, TransferFunction
from .volume_io import VolumeSource, open_volume

__version__ = _core.__version__

__all__ = ["METHODS", "MODES", "PRESETS", "PixelrayError", "Store", "TransferFunction", "View", "VolumeSource", "build", "open_store", "open_volume", "render", "render_view",
           "show", "write_png"]


def show(store, **traits):
    """The browser client on `store` as a Jupyter widget (`pixelray.notebook.Viewer`; needs the
    `notebook` extra)."""
    from .notebook import show as _show

    return _show(store, **traits)
