"""pixelray in a Jupyter notebook: `pixelray.show(store)` returns a `Viewer`, an anywidget that
embeds the browser client, and `Viewer.image()` renders a view on the CPU (an `Image` that a
notebook shows as a PNG).

The client runs in an iframe the widget writes (web/src/widget.ts). It has no server: each
request it makes (the API and the store's files) arrives here as a custom message, is answered
by the server's own app (`server.app.create_app`) called in this process, and goes back with the
response's bytes, so a notebook on a remote kernel works where no port of the kernel's machine
can be reached. The client's state is mirrored in the traits `mode`, the camera (`direction`,
`zoom`, `center`), `tf`, `tf_points` and `density` (and the whole of it in `state`, as the page's URL would hold it):
read them to see what the user looks at, set them to change it.

Needs the `notebook` extra (`pip install 'pixelray[notebook]'`: anywidget)."""

from __future__ import annotations

import asyncio
import dataclasses
import importlib.resources
import math
import os
import threading
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from .errors import PixelrayError
from .registry import MODES
from .store import Store, open_store
from .tf import PRESETS, TransferFunction

try:
    import anywidget
    import traitlets
except ImportError as e:  # pragma: no cover - the extra is part of the test environment
    raise PixelrayError("pixelray's notebook viewer needs anywidget: pip install 'pixelray[notebook]'.") from e

__all__ = ["Image", "Viewer", "show"]

#: The built client (`make web`): the page's HTML and the notebook's single-file modules.
_WEB = importlib.resources.files("pixelray") / "web"


def _client_file(name: str) -> str:
    f = _WEB / name
    if not f.is_file():
        raise PixelrayError(f"the browser client is not built ({name} is missing): run `make web`, or install pixelray from a wheel.")
    return f.read_text(encoding="utf-8")


class _Loop:
    """One event loop in a daemon thread, on which the server's app answers the viewers' requests
    (the kernel's own loop runs the cells; a request is not held up by a running cell)."""

    _lock = threading.Lock()
    _loop: asyncio.AbstractEventLoop | None = None

    @classmethod
    def get(cls) -> asyncio.AbstractEventLoop:
        with cls._lock:
            if cls._loop is None:
                loop = asyncio.new_event_loop()
                threading.Thread(target=loop.run_forever, name="pixelray-notebook", daemon=True).start()
                cls._loop = loop
            return cls._loop


async def _call(app, method: str, path: str, headers: dict) -> tuple[int, dict, bytes]:
    """One request to the ASGI `app`, in this process: its status, headers and body."""
    raw, _, query = path.partition("?")
    hdrs = [(b"host", b"localhost")] + [(str(k).lower().encode("latin-1"), str(v).encode("latin-1")) for k, v in headers.items()
                                        if str(k).lower() != "host"]
    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": method, "scheme": "http",
             "path": unquote(raw), "raw_path": raw.encode("latin-1"), "query_string": query.encode("latin-1"), "root_path": "",
             "headers": hdrs, "client": ("127.0.0.1", 0), "server": ("localhost", 80)}
    got = {"status": 500, "headers": {}, "body": []}
    asked = False

    async def receive():
        nonlocal asked
        if not asked:
            asked = True
            return {"type": "http.request", "body": b"", "more_body": False}
        await asyncio.Event().wait()  # the client never goes away mid-request

    async def send(m):
        if m["type"] == "http.response.start":
            got["status"] = m["status"]
            got["headers"] = {k.decode("latin-1"): v.decode("latin-1") for k, v in m.get("headers", [])}
        elif m["type"] == "http.response.body":
            got["body"].append(m.get("body", b""))

    await app(scope, receive, send)
    return got["status"], got["headers"], b"".join(got["body"])


def _unit(v) -> list[float]:
    from ._vector import unit_vector

    return [float(x) for x in unit_vector(v, "direction")]


class Image:
    """A rendered view: premultiplied RGBA float32 `rgba` `(N, N, 4)` over a grey `background`
    (0 black, 1 white); shown in a notebook as a PNG."""

    def __init__(self, rgba: np.ndarray, background: float = 0.0, about: str = ""):
        self.rgba = rgba
        self.background = background
        self.about = about

    def rgb8(self) -> np.ndarray:
        from .render import to_rgb8

        return to_rgb8(self.rgba, self.background)

    def _repr_png_(self) -> bytes:
        from .render import png_bytes

        return png_bytes(self.rgba, self.background)

    def save(self, path: str | os.PathLike) -> Path:
        from .render import write_png

        return write_png(path, self.rgba, self.background)

    def __repr__(self) -> str:
        n = self.rgba.shape[0]
        return f"<pixelray.notebook.Image {n}×{n}{': ' + self.about if self.about else ''}>"


class Viewer(anywidget.AnyWidget):
    """The browser client on one store, in a notebook cell (see the module docstring)."""

    _esm = Path(str(_WEB / "notebook" / "widget.js"))
    _client_html = traitlets.Unicode().tag(sync=True)
    _client_js = traitlets.Unicode().tag(sync=True)
    #: The store's name in the client (its dataset).
    dataset = traitlets.Unicode().tag(sync=True)
    #: The whole client state, as the page's URL hash holds it (docs/client.md); set by the client.
    state = traitlets.Unicode("").tag(sync=True)
    mode = traitlets.Unicode("mip").tag(sync=True)
    #: The camera's direction into the volume (a unit vector).
    direction = traitlets.List(traitlets.Float(), default_value=[0.0, -1.0, 0.0], minlen=3, maxlen=3).tag(sync=True)
    #: The image's magnification on the screen (0.5 to 32) and the image point at the screen's
    #: centre (u, v in 0..1, row 0 at the top): the page's zoom and pan.
    zoom = traitlets.Float(1.0).tag(sync=True)
    center = traitlets.List(traitlets.Float(), default_value=[0.5, 0.5], minlen=2, maxlen=2).tag(sync=True)
    #: A preset's name, or "custom" with `tf_points` ([s, r, g, b, a] rows, s in 0..1).
    tf = traitlets.Unicode("ct_bone").tag(sync=True)
    tf_points = traitlets.List(traitlets.List(traitlets.Float(), minlen=5, maxlen=5), default_value=[]).tag(sync=True)
    #: The TF's density scale (None: the preset's).
    density = traitlets.Float(None, allow_none=True).tag(sync=True)
    #: The viewer's height on the page, in CSS pixels.
    height = traitlets.Int(600).tag(sync=True)

    def __init__(self, store: Store | str | os.PathLike, **traits):
        st = store if isinstance(store, Store) else open_store(store)
        from .server.app import create_app

        self.store = st
        self._app = create_app(st.path)
        if "direction" not in traits and st.views:
            # On a view sample: the first image is the sample itself.
            traits["direction"] = [float(x) for x in st.views[0].direction]
        super().__init__(_client_html=_client_file("index.html"), _client_js=_client_file("notebook/client.js"),
                         dataset=Path(st.path).resolve().name, **traits)
        self.on_msg(self._on_msg)

    @traitlets.validate("mode")
    def _valid_mode(self, proposal):
        if proposal["value"] not in MODES:
            raise traitlets.TraitError(f"unknown mode '{proposal['value']}' (expected one of {', '.join(MODES)}).")
        return proposal["value"]

    @traitlets.validate("direction")
    def _valid_direction(self, proposal):
        try:
            return _unit(proposal["value"])
        except PixelrayError as e:
            raise traitlets.TraitError(str(e)) from None

    @traitlets.validate("zoom")
    def _valid_zoom(self, proposal):
        z = proposal["value"]
        if not (0.5 <= z <= 32):
            raise traitlets.TraitError(f"zoom {z} must be 0.5 to 32 (the page's range).")
        return z

    @traitlets.validate("center")
    def _valid_center(self, proposal):
        c = [float(x) for x in proposal["value"]]
        if not all(0.0 <= x <= 1.0 for x in c):
            raise traitlets.TraitError(f"center {c} must be an image point (u, v) in 0..1.")
        return c

    @traitlets.validate("density")
    def _valid_density(self, proposal):
        d = proposal["value"]
        if d is not None and not (math.isfinite(d) and d >= 0):
            raise traitlets.TraitError(f"density {d} must be 0 or more (the page's rule), or None for the preset's.")
        return d

    @traitlets.validate("tf")
    def _valid_tf(self, proposal):
        if proposal["value"] != "custom" and proposal["value"] not in PRESETS:
            raise traitlets.TraitError(f"unknown TF '{proposal['value']}' (a preset: {', '.join(PRESETS)}; or 'custom' with tf_points).")
        return proposal["value"]

    @property
    def transfer_function(self) -> TransferFunction:
        """The TF the viewer shows (its preset, or its custom points), with its density."""
        if self.tf == "custom":
            if not self.tf_points:
                raise PixelrayError("the viewer's TF is 'custom' but has no points.")
            spec = {"points": [list(p) for p in self.tf_points]}
            if self.density is not None:
                spec["density_scale"] = self.density
            return TransferFunction.load(spec)
        t = TransferFunction.load(self.tf)
        # The preset with the page's density (its table size and tie kept; a new core TF).
        return t if self.density is None else dataclasses.replace(t, density_scale=float(self.density), _core_tf=None)

    def set_tf(self, tf) -> None:
        """Show `tf` (a preset name, a JSON path, a dict or a `TransferFunction`)."""
        if isinstance(tf, str) and tf in PRESETS:
            with self.hold_sync():
                self.tf, self.tf_points, self.density = tf, [], None
            return
        t = TransferFunction.load(tf)
        with self.hold_sync():
            self.tf_points = [[float(x) for x in p] for p in t.points]
            self.density = float(t.density_scale)
            self.tf = "custom"

    def image(self, *, mode: str | None = None, tf=None, direction=None, image_px: int | None = None) -> Image:
        """The viewer's view (or another mode, TF or direction) rendered on the CPU from the store:
        the view sample itself where the direction is one (within 0.5°), else the store's
        rendering between samples that `pixelray render --direction` uses."""
        from .offsample import default_method, nearest_views, render_view
        from .render import render

        mode = self.mode if mode is None else mode
        if mode not in MODES:
            raise PixelrayError(f"unknown mode '{mode}' (expected one of {', '.join(MODES)}).")
        t = self.transfer_function if tf is None else TransferFunction.load(tf)
        d = np.array(_unit(self.direction if direction is None else direction))
        st = self.store
        bg = 1.0 if mode == "absorption" else 0.0
        (v, deg), = nearest_views(st, d, 1)
        if deg <= 0.5 and (image_px is None or int(image_px) == st.image_px):
            return Image(render(st, v, mode=mode, tf=t), bg, f"{mode}, view {v.id}")
        method = default_method(st, mode)
        if method is None:
            raise PixelrayError(f"{mode} between view samples needs a store built with --ortho3; the nearest sample is view {v.id}, {deg:.1f}° away.")
        return Image(render_view(st, direction=list(d), method=method, mode=mode, tf=t, image_px=image_px), bg, f"{mode}, {method}")

    def _on_msg(self, _widget, content, _buffers) -> None:
        if not isinstance(content, dict) or content.get("type") != "request":
            return
        rid, method, path = content.get("id"), str(content.get("method", "GET")), str(content.get("path", "/"))
        headers = content.get("headers") if isinstance(content.get("headers"), dict) else {}
        if method not in ("GET", "HEAD") or not path.startswith("/"):
            # The viewer only reads its store (no on-demand views: it serves no --volume).
            self.send({"type": "reply", "id": rid, "status": 405, "status_text": "Method Not Allowed", "headers": {}}, [b""])
            return
        fut = asyncio.run_coroutine_threadsafe(_call(self._app, method, path, headers), _Loop.get())

        def done(f):
            try:
                status, hdrs, body = f.result()
            except Exception as e:  # the app answers errors itself; this is a bug in it
                status, hdrs, body = 500, {"content-type": "text/plain"}, f"{type(e).__name__}: {e}".encode()
            keep = {k: v for k, v in hdrs.items() if k in ("content-type", "content-length", "content-range", "etag", "cache-control")}
            self.send({"type": "reply", "id": rid, "status": status, "status_text": "", "headers": keep}, [body])

        fut.add_done_callback(done)


def show(store: Store | str | os.PathLike, **traits) -> Viewer:
    """The browser client on `store` (a `Store` or its path) as a notebook widget; `traits` set
    its starting `mode`, `direction`, `tf`, `height` … (see `Viewer`)."""
    tf = traits.pop("tf", None)
    v = Viewer(store, **traits)
    if tf is not None:
        v.set_tf(tf)
    return v
