"""The server (Starlette + uvicorn).

Routes:
  GET /api/datasets            every store: name, views, image size, volume summary
  GET /api/datasets/{name}     the store's manifest (its root `pixelray` attributes)
  GET /api/presets             the TF presets (JSON as in docs/tf-format.md)
  POST /api/datasets/{name}/views      with `serve --volume`: a view sample at a direction,
                               computed on demand ({"direction": [x, y, z], "up"?, "image_px"?,
                               "client"?}); answers its job: queued (with its queue position),
                               running, done (with the view's listing entry) or dropped
  GET /api/datasets/{name}/views/{job} that job's state
  GET /stores/{name}/{path}    store files as static bytes: HTTP Range, ETag, long-lived cache
                               headers once the store is complete (stores are immutable then);
                               never compressed on the fly (chunks are zstd already)
  GET /  and  /assets/...      the built web client (web/dist)

Every file path is resolved and must stay inside its store; hidden entries (the build lock,
partial views) and anything else are 404, whatever the encoding.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from importlib import resources
from pathlib import Path

from starlette.applications import Starlette
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from ..errors import PixelrayError
from .ondemand import Busy, OnDemand, RequestError

IMMUTABLE = "public, max-age=31536000, immutable"
WEB_DIST = Path(os.environ.get("PIXELRAY_WEB_DIST", Path(__file__).resolve().parents[3] / "web" / "dist"))


def _store_meta(path: Path) -> dict | None:
    try:
        root = json.loads((path / "zarr.json").read_text())
    except (OSError, ValueError):
        return None
    meta = root.get("attributes", {}).get("pixelray")
    return meta if isinstance(meta, dict) and meta.get("format") else None


def _valid_range(value: str) -> bool:
    """Whether `value` is a syntactically valid byte-range set (`bytes=a-b, a-, -n`, each
    first ≤ last): only such a header is answered as a range."""
    unit, _, specs = value.partition("=")
    if unit.strip().lower() != "bytes" or not specs.strip():
        return False
    for spec in specs.split(","):
        first, dash, last = spec.strip().partition("-")
        if not dash or not (first.isdigit() or last.isdigit()) or (first and not first.isdigit()) or (last and not last.isdigit()):
            return False
        if first and last and int(first) > int(last):
            return False
    return True


def find_stores(root: str | os.PathLike) -> dict[str, Path]:
    """Name → path of the stores at `root`: `root` itself, or its immediate sub-directories."""
    root = Path(root)
    if not root.is_dir():
        raise PixelrayError(f"{root}: no such directory (give a store or a directory of stores).")
    if _store_meta(root) is not None:
        return {root.name: root.resolve()}
    found = {p.name: p.resolve() for p in sorted(root.iterdir()) if p.is_dir() and not p.name.startswith(".") and _store_meta(p) is not None}
    if not found:
        raise PixelrayError(f"{root}: neither a pixelray store nor a directory holding any.")
    return found


#: Largest request body the API reads (a direction needs a few dozen bytes).
MAX_BODY = 4096


def _error(status: int, msg: str) -> JSONResponse:
    return JSONResponse({"error": msg}, status_code=status)


def _summary(name: str, path: Path) -> dict:
    m = _store_meta(path) or {}
    views_dir = path / "views"
    groups = {p.name for p in views_dir.iterdir() if p.is_dir() and not p.name.startswith(".")} if views_dir.is_dir() else set()
    # A derived antipode (format 3) is there when the view it is derived from is.
    done = sum(1 for v in m.get("views", []) if f"{int(v.get('antipode_of', v['id'])):06d}" in groups)
    vol = m.get("volume", {})
    build = m.get("build", {})
    return {"name": name, "url": f"/stores/{name}/", "status": m.get("status"), "views": done, "views_planned": len(m.get("views", [])),
            "image_px": build.get("image_px"), "level": build.get("level"), "epsilon": build.get("epsilon"),
            "quality_db": build.get("quality_db"), "format_version": m.get("format_version"),
            "volume": {k: vol.get(k) for k in ("source", "dims", "spacing", "dtype", "value_range")}}


def _safe_file(base: Path, rel: str) -> Path:
    """`base / rel` if it is a regular, non-hidden file inside `base`, else 404."""
    if not rel or "\x00" in rel or "\\" in rel:
        raise HTTPException(404)
    parts = rel.split("/")
    if any(p in ("", ".", "..") or p.startswith(".") for p in parts):
        raise HTTPException(404)
    try:
        p = (base / rel).resolve(strict=True)
        root = base.resolve(strict=True)
    except (OSError, RuntimeError):
        raise HTTPException(404)
    # Where a link inside the store leads counts: never to a hidden file (the build lock,
    # partial views, the source record).
    if root not in p.parents or not p.is_file() or any(q.startswith(".") for q in p.relative_to(root).parts):
        raise HTTPException(404)
    return p


def _presets() -> dict:
    out = {}
    for f in sorted(resources.files("pixelray.presets").iterdir(), key=lambda f: f.name):
        if f.name.endswith(".json"):
            out[f.name[:-5]] = json.loads(f.read_text())
    return out


class Throttle:
    """ASGI middleware simulating a slow link for benchmarks: every response waits `latency_s`,
    and all bodies share one `mbit_s` pipe (paced chunk by chunk across connections)."""

    def __init__(self, app, *, mbit_s: float, latency_ms: float):
        import asyncio

        self.app = app
        self.rate = mbit_s * 1e6 / 8
        self.latency = latency_ms / 1000
        self.free_at = 0.0
        self.lock = asyncio.Lock()

    async def __call__(self, scope, receive, send):
        import asyncio
        import time

        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def paced(msg):
            if msg["type"] == "http.response.start":
                await asyncio.sleep(self.latency)
            elif msg["type"] == "http.response.body" and msg.get("body"):
                async with self.lock:
                    now = time.monotonic()
                    self.free_at = max(self.free_at, now) + len(msg["body"]) / self.rate
                    wait = self.free_at - now
                await asyncio.sleep(wait)
            await send(msg)

        await self.app(scope, receive, paced)


def create_app(root: str | os.PathLike, *, web_dist: Path | None = None, throttle: tuple[float, float] | None = None,
               ondemand: dict[str, OnDemand] | None = None, allowed_hosts: list[str] | None = None):
    """The server's ASGI app for the stores at `root`; `ondemand` maps a store's name to the
    `OnDemand` that computes its view samples on request (none: off for every store);
    `allowed_hosts`: the `Host` names it answers (others get 400; None: any)."""
    stores = find_stores(root)
    dist = web_dist or WEB_DIST
    ondemand = ondemand or {}

    async def datasets(request: Request) -> Response:
        return JSONResponse([{**_summary(n, p), "ondemand": n in ondemand} for n, p in stores.items()])

    async def manifest(request: Request) -> Response:
        from ..store.writer import read_ondemand

        name = request.path_params["name"]
        if name not in stores:
            raise HTTPException(404, f"no dataset named {name!r}")
        found = _store_meta(stores[name])
        if found is None:
            return _error(404, f"dataset {name!r} has no readable store metadata (its zarr.json is missing or damaged).")
        meta = dict(found)
        meta["ondemand"] = {"enabled": name in ondemand, "views": read_ondemand(stores[name])}
        return JSONResponse(meta, headers={"Cache-Control": "no-cache"})

    async def request_view(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in stores:
            return _error(404, f"no dataset named {name!r}")
        od = ondemand.get(name)
        if od is None:
            return _error(404, f"dataset {name!r} has no on-demand view samples (start the server with --volume).")
        body = b""
        async for chunk in request.stream():
            body += chunk
            if len(body) > MAX_BODY:
                return _error(413, f"the request body is larger than {MAX_BODY} bytes.")
        try:
            req = json.loads(body)
        except (ValueError, RecursionError):
            return _error(400, 'the request body must be JSON such as {"direction": [0, 0, -1]}.')
        if not isinstance(req, dict) or "direction" not in req:
            return _error(400, 'the request body must be a JSON object with a "direction" [x, y, z].')
        unknown = set(req) - {"direction", "up", "image_px", "client"}
        if unknown:
            return _error(400, f"unknown fields {sorted(unknown)}; expected direction, up, image_px, client.")
        client = req.get("client") or request.headers.get("x-pixelray-client") or (request.client.host if request.client else "anonymous")
        try:
            job = od.submit(req["direction"], req.get("up"), req.get("image_px"), client=str(client))
        except RequestError as e:
            return _error(400, str(e))
        except Busy as e:
            return _error(503, str(e))
        return JSONResponse(job, status_code=200 if job["status"] == "done" else 202, headers={"Cache-Control": "no-store"})

    async def view_job(request: Request) -> Response:
        name = request.path_params["name"]
        od = ondemand.get(name)
        if od is None:
            return _error(404, f"dataset {name!r} has no on-demand view samples.")
        job = od.status(request.path_params["job"])
        if job is None:
            return _error(404, f"no job {request.path_params['job']} (jobs are kept for a while after they end).")
        return JSONResponse(job, headers={"Cache-Control": "no-store"})

    async def presets(request: Request) -> Response:
        return JSONResponse(_presets())

    async def store_file(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in stores:
            raise HTTPException(404)
        base = stores[name]
        p = _safe_file(base, request.path_params["path"])
        complete = (_store_meta(base) or {}).get("status") == "complete"
        # The on-demand listing grows while the server runs; the views in it never change.
        listing = request.path_params["path"] == "ondemand/zarr.json"
        headers = {"Cache-Control": IMMUTABLE if complete and not listing else "no-cache"}
        rng = request.headers.get("range")
        if rng is not None and not _valid_range(rng):
            # A Range header that is not a valid byte-range set is ignored (RFC 9110 §14.2): the whole file.
            request.scope["headers"] = [(k, v) for k, v in request.scope["headers"] if k.lower() != b"range"]
        resp = FileResponse(p, headers=headers, stat_result=os.stat(p),
                            media_type="application/json" if p.name == "zarr.json" else "application/octet-stream")
        tags = [t.strip() for t in request.headers.get("if-none-match", "").split(",")]
        if resp.headers["etag"] in tags:
            return Response(status_code=304, headers={"ETag": resp.headers["etag"], **headers})
        return resp

    async def index(request: Request) -> Response:
        page = dist / "index.html"
        if not page.is_file():
            return HTMLResponse("<h1>pixelray</h1><p>The web client is not built: run <code>make web</code>.</p>"
                                f"<p>Datasets: {', '.join(stores)}</p>", status_code=503)
        return FileResponse(page, headers={"Cache-Control": "no-cache"})

    routes = [
        Route("/", index),
        Route("/api/datasets", datasets),
        Route("/api/datasets/{name}", manifest),
        Route("/api/datasets/{name}/views", request_view, methods=["POST"]),
        Route("/api/datasets/{name}/views/{job:int}", view_job),
        Route("/api/presets", presets),
        Route("/stores/{name}/{path:path}", store_file),
    ]
    if (dist / "assets").is_dir():
        routes.append(Mount("/assets", StaticFiles(directory=dist / "assets")))
    for extra in ("harness.html",):
        if (dist / extra).is_file():
            routes.append(Route(f"/{extra}", lambda request, f=dist / extra: FileResponse(f, headers={"Cache-Control": "no-cache"})))
    from starlette.middleware import Middleware
    from starlette.middleware.trustedhost import TrustedHostMiddleware

    app = Starlette(routes=routes, middleware=[Middleware(TrustedHostMiddleware, allowed_hosts=allowed_hosts)] if allowed_hosts else [])
    return Throttle(app, mbit_s=throttle[0], latency_ms=throttle[1]) if throttle else app


def free_port(host: str, start: int) -> int:
    """`start`, or the next port on `host` that nothing listens on."""
    import socket

    for port in range(start, start + 50):
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
            try:
                s.bind((host, port))
                return port
            except OSError:
                continue
    raise PixelrayError(f"no free port on {host} from {start} to {start + 49}.")


class Served:
    """`pixelray serve ROOT` in a child process on a free loopback port (tests, benchmarks):
    `with Served(root) as url: ...`; Ctrl-C (SIGINT) stops it on exit."""

    def __init__(self, root: str | os.PathLike, *extra: str, env: dict | None = None):
        self.args = [sys.executable, "-m", "pixelray.cli", "serve", str(root), *extra]
        self.env = env

    def __enter__(self) -> str:
        import subprocess
        import time
        import urllib.request

        port = free_port("127.0.0.1", 20000 + os.getpid() % 20000)
        self.proc = subprocess.Popen([*self.args, "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env=self.env)
        self.first_line = self.proc.stdout.readline()
        url = f"http://127.0.0.1:{port}/"
        for _ in range(400):
            try:
                urllib.request.urlopen(url + "api/datasets", timeout=2)
                return url
            except OSError:
                if self.proc.poll() is not None:
                    raise PixelrayError(f"pixelray serve stopped: {self.proc.stderr.read().strip()}")
                time.sleep(0.05)
        raise PixelrayError(f"pixelray serve did not answer at {url}")

    def __exit__(self, *exc) -> None:
        self.proc.send_signal(signal.SIGINT)
        self.out, self.err = self.proc.communicate(timeout=20)


def _survive_clients() -> None:
    """A server outlives its clients: a write to a client that hung up is an error of that
    connection (EPIPE), not SIGPIPE ending the process (the CLI restores SIGPIPE's default
    for its other commands), and idle connections may use every descriptor the system allows."""
    import threading

    if hasattr(signal, "SIGPIPE") and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGPIPE, signal.SIG_IGN)
    try:
        import resource
    except ImportError:  # not on Windows
        return
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = hard if hard != resource.RLIM_INFINITY else max(soft, 65536)
    if soft != resource.RLIM_INFINITY and soft < want:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (want, hard))
        except (ValueError, OSError):
            pass


def serve(root: str | os.PathLike, *, host: str = "127.0.0.1", port: int = 8000, throttle: tuple[float, float] | None = None,
          volumes: dict[str, str | None] | None = None, compute_workers: int | None = None) -> int:
    """Serve the stores at `root`. `volumes` maps store names to their source volumes (None:
    the path the store records) for on-demand view samples, cast on `compute_workers` threads."""
    import socket
    import threading

    import uvicorn

    stores = find_stores(root)
    ondemand: dict[str, OnDemand] = {}
    try:
        for name, src in (volumes or {}).items():
            ondemand[name] = OnDemand(stores[name], src, threads=compute_workers)
    except BaseException:
        for od in ondemand.values():
            od.close()
        raise
    for od in ondemand.values():
        threading.Thread(target=od.warm, name="pixelray-warm", daemon=True).start()
    # Bound to loopback, the server answers only loopback names: a page of another site whose
    # name a DNS rebinding points at 127.0.0.1 cannot read it.
    loopback = host in ("127.0.0.1", "localhost", "::1") or host.startswith("127.")
    app = create_app(root, throttle=throttle, ondemand=ondemand,
                     allowed_hosts=["localhost", "127.0.0.1", "[::1]", host if ":" not in host else f"[{host}]"] if loopback else None)
    _survive_clients()
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        # As uvicorn binds: a port whose last connections still linger (TIME_WAIT) is free.
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as e:
            raise PixelrayError(f"cannot listen on {host}:{port} ({e.strerror}); pass another --port.")
    config = uvicorn.Config(app, host=host, port=port, log_level="warning", access_log=False)
    server = uvicorn.Server(config)
    shown = f"[{host}]" if ":" in host else host
    extra = f"; view samples on demand for {', '.join(ondemand)}" if ondemand else ""
    print(f"serving {', '.join(stores)} at http://{shown}:{port}/  (Ctrl-C stops){extra}", flush=True)
    try:
        server.run()
    except KeyboardInterrupt:
        pass
    finally:
        for od in ondemand.values():
            od.close()
    return 0


if __name__ == "__main__":  # pragma: no cover
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.exit(serve(sys.argv[1]))
