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
  GET /  and  /assets/...      the built web client (pixelray/web, `make web`); the page comes
                               with the list of datasets and the first one's manifest (`boot_script`)

Every file path is resolved and must stay inside its store; hidden entries (the build lock,
partial views) and anything else are 404, whatever the encoding.
"""

from __future__ import annotations

import importlib.resources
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
WEB_DIST = Path(os.environ.get("PIXELRAY_WEB_DIST") or str(importlib.resources.files("pixelray") / "web"))


def _json_doc(path: Path):
    """The JSON document at `path` (None: missing or not JSON), parsed again only when the file
    changes (a new inode, size or mtime: every write in a store is a rename or a new file).
    Each file request asks its store's root and its view's group."""
    try:
        st = path.stat()
    except OSError:
        return None
    key = (st.st_ino, st.st_size, st.st_mtime_ns)
    hit = _DOCS.get(path)
    if hit is None or hit[0] != key:
        try:
            doc = json.loads(path.read_bytes())
        except (OSError, ValueError, RecursionError):
            doc = None
        if len(_DOCS) > 8192:
            _DOCS.clear()
        hit = _DOCS[path] = (key, doc)
    return hit[1]


_DOCS: dict = {}


def _store_meta(path: Path) -> dict | None:
    root = _json_doc(path / "zarr.json")
    meta = root.get("attributes", {}).get("pixelray") if isinstance(root, dict) and isinstance(root.get("attributes"), dict) else None
    return meta if isinstance(meta, dict) and meta.get("format") else None


class _StoreFile(FileResponse):
    """A file response that reads 1 MiB at a time (a thread hop per read)."""

    chunk_size = 1 << 20


#: Files up to this size are read in one call on the event loop (bytes).
SMALL_FILE = 1 << 20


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


def _listed(base: Path, rel: str) -> list | None:
    """`[bytes, crc32c]` of a view's file as its group's manifest lists it (None: not a view's
    array file, or not listed: a chunk of fill value only is not stored)."""
    parts = rel.split("/")
    if len(parts) < 4 or parts[0] not in ("views", "ondemand") or not parts[1].isdigit() or any(p.startswith(".") for p in parts):
        return None
    doc = _json_doc(base / parts[0] / parts[1] / "zarr.json")
    files = doc.get("attributes", {}).get("files") if isinstance(doc, dict) and isinstance(doc.get("attributes"), dict) else None
    entry = files.get("/".join(parts[2:])) if isinstance(files, dict) else None
    return entry if isinstance(entry, list) and len(entry) == 2 else None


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


#: The cookie a page opened as `/?token=T` keeps its token in (sent with every request it makes).
TOKEN_COOKIE = "pixelray_token"


def read_tokens(path: str | os.PathLike) -> dict[str, list[str]]:
    """`--token-file`: a JSON object mapping a dataset's name (or `*`, every dataset) to the
    bearer tokens that may read it."""
    from .._json_spec import read_spec

    doc, where = read_spec(str(path), {}, "token")
    if not isinstance(doc, dict) or not doc:
        raise PixelrayError(f"{where}: a token file is a JSON object such as {{\"ct_chest\": [\"TOKEN\"], \"*\": [\"ADMIN-TOKEN\"]}}.")
    for name, tokens in doc.items():
        if not (isinstance(tokens, list) and tokens and all(isinstance(t, str) and len(t) >= 16 and t.isprintable() and " " not in t for t in tokens)):
            raise PixelrayError(f"{where}: the tokens of {name!r} must be a list of strings of at least 16 printable characters, no spaces.")
    return doc


def _check_token_names(tokens: dict | None, stores: dict, where: str) -> None:
    """A token file may name only datasets that are served (and `*`)."""
    unknown = sorted(set(tokens or {}) - set(stores) - {"*"})
    if unknown:
        raise PixelrayError(f"{where} names datasets that are not served: {', '.join(unknown)} (datasets: {', '.join(stores)}).")


#: A manifest larger than this (a store of many views) is not put into the page: the page asks for it.
BOOT_MANIFEST_BYTES = 128 << 10


def boot_script(datasets: list[dict], manifests: dict[str, dict]) -> str:
    """The page's first API answers as a JSON script element `pixelray-boot` (web/src/api/store.ts
    reads it): `datasets` as `/api/datasets` lists them, and the manifests in `manifests` that
    are at most `BOOT_MANIFEST_BYTES` long. `<` is escaped, so no text of a store closes the element."""
    kept = {}
    for name, meta in manifests.items():
        text = json.dumps(meta, separators=(",", ":"))
        if len(text) <= BOOT_MANIFEST_BYTES:
            kept[name] = meta
    body = json.dumps({"datasets": datasets, "manifests": kept}, separators=(",", ":")).replace("<", "\\u003c")
    return f'<script type="application/json" id="pixelray-boot">{body}</script>'


def create_app(root: str | os.PathLike, *, web_dist: Path | None = None, throttle: tuple[float, float] | None = None,
               ondemand: dict[str, OnDemand] | None = None, allowed_hosts: list[str] | None = None, cors_origins: list[str] | None = None,
               tokens: dict[str, list[str]] | None = None):
    """The server's ASGI app for the stores at `root`; `ondemand` maps a store's name to the
    `OnDemand` that computes its view samples on request (none: off for every store);
    `allowed_hosts`: the `Host` names it answers (others get 400; None or `*`: any);
    `cors_origins`: the origins whose pages may read it from another site (none: same-origin only);
    `tokens`: dataset name (or `*`) → the bearer tokens that may read it (None: open to all)."""
    import hmac

    stores = find_stores(root)
    dist = web_dist or WEB_DIST
    ondemand = ondemand or {}
    _check_token_names(tokens, stores, "the token file")

    def may_read(request: Request, name: str) -> bool:
        """Whether the request's token (`Authorization: Bearer T`, or the page's cookie) may read `name`."""
        if tokens is None:
            return True
        auth = request.headers.get("authorization", "")
        given = auth[7:].strip() if auth[:7].lower() == "bearer " else request.cookies.get(TOKEN_COOKIE, "")
        if not given:
            return False
        ok = False
        for t in (*tokens.get(name, ()), *tokens.get("*", ())):
            ok |= hmac.compare_digest(t.encode(), given.encode())
        return ok

    def refused() -> Response:
        return JSONResponse({"error": "this dataset needs a token: open the page as /?token=TOKEN, or send Authorization: Bearer TOKEN."},
                            status_code=401, headers={"WWW-Authenticate": "Bearer", "Cache-Control": "no-store"})

    def listing(request: Request) -> list[dict] | None:
        """The datasets `request` may read, as `/api/datasets` lists them; None: it may read none
        of a server behind tokens."""
        shown = [n for n in stores if may_read(request, n)]
        if tokens is not None and not shown:
            return None
        return [{**_summary(n, stores[n]), "ondemand": n in ondemand} for n in shown]

    def meta_of(name: str) -> dict | None:
        """The manifest of dataset `name` (a readable one), as `/api/datasets/{name}` gives it;
        None: its store's metadata is missing or damaged."""
        from ..store.writer import read_ondemand

        found = _store_meta(stores[name])
        if found is None:
            return None
        meta = dict(found)
        meta["ondemand"] = {"enabled": name in ondemand, "views": read_ondemand(stores[name])}
        return meta

    async def datasets(request: Request) -> Response:
        shown = listing(request)
        if shown is None:
            return refused()
        return JSONResponse(shown, headers={"Cache-Control": "no-store"} if tokens is not None else None)

    async def manifest(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in stores:
            raise HTTPException(404, f"no dataset named {name!r}")
        if not may_read(request, name):
            return refused()
        meta = meta_of(name)
        if meta is None:
            return _error(404, f"dataset {name!r} has no readable store metadata (its zarr.json is missing or damaged).")
        return JSONResponse(meta, headers={"Cache-Control": "no-cache"})

    async def request_view(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in stores:
            return _error(404, f"no dataset named {name!r}")
        if not may_read(request, name):
            return refused()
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
        unknown = set(req) - {"direction", "up", "image_px", "client", "window"}
        if unknown:
            return _error(400, f"unknown fields {sorted(unknown)}; expected direction, up, image_px, client, window.")
        client = req.get("client") or request.headers.get("x-pixelray-client") or (request.client.host if request.client else "anonymous")
        try:
            job = od.submit(req["direction"], req.get("up"), req.get("image_px"), client=str(client), window=req.get("window"))
        except RequestError as e:
            return _error(400, str(e))
        except Busy as e:
            return _error(503, str(e))
        return JSONResponse(job, status_code=200 if job["status"] == "done" else 202, headers={"Cache-Control": "no-store"})

    async def view_job(request: Request) -> Response:
        name = request.path_params["name"]
        if name in stores and not may_read(request, name):
            return refused()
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
        if not may_read(request, name):
            return refused()
        base = stores[name]
        rel = request.path_params["path"]
        try:
            p = _safe_file(base, rel)
        except HTTPException:
            if _listed(base, rel) is not None:
                return _error(500, f"{name}/{rel}: the store lists this file but it is missing: the store is damaged (run pixelray verify).")
            raise
        listed = _listed(base, rel)
        st = os.stat(p)
        if listed is not None and listed[0] != st.st_size:
            return _error(500, f"{name}/{rel}: {st.st_size} bytes where the store wrote {listed[0]}: the store is damaged (run pixelray verify).")
        complete = (_store_meta(base) or {}).get("status") == "complete"
        # The on-demand listing grows while the server runs; the views in it never change.
        listing = request.path_params["path"] == "ondemand/zarr.json"
        # A store behind tokens is cached by the browser only (not by shared caches).
        headers = {"Cache-Control": (IMMUTABLE if tokens is None else IMMUTABLE.replace("public", "private")) if complete and not listing else "no-cache"}
        rng = request.headers.get("range")
        if rng is not None and not _valid_range(rng):
            # A Range header that is not a valid byte-range set is ignored (RFC 9110 §14.2): the whole file.
            request.scope["headers"] = [(k, v) for k, v in request.scope["headers"] if k.lower() != b"range"]
            rng = None
        media = "application/json" if p.name == "zarr.json" else "application/octet-stream"
        resp = _StoreFile(p, headers=headers, stat_result=st, media_type=media)
        tags = [t.strip() for t in request.headers.get("if-none-match", "").split(",")]
        if resp.headers["etag"] in tags:
            return Response(status_code=304, headers={"ETag": resp.headers["etag"], **headers})
        if rng is None and request.method == "GET" and st.st_size <= SMALL_FILE:
            # Most store files are a few kB: read at once, not 64 kB at a time through a thread
            # (each hop costs more than the read); the same headers as the file response.
            body = p.read_bytes()
            if len(body) == st.st_size:
                return Response(body, headers=dict(resp.headers), media_type=media)
        return resp

    async def index(request: Request) -> Response:
        given = request.query_params.get("token")
        if given is not None:
            # `/?token=T`: the page keeps T in a cookie (sent with each of its requests, the fetch
            # worker's too) and reloads without it in its address.
            from urllib.parse import urlencode

            rest = urlencode([(k, v) for k, v in request.query_params.multi_items() if k != "token"])
            r = Response(status_code=303, headers={"Location": "/" + (f"?{rest}" if rest else ""), "Cache-Control": "no-store"})
            r.set_cookie(TOKEN_COOKIE, given, httponly=True, samesite="strict", secure=request.url.scheme == "https", path="/")
            return r
        page = dist / "index.html"
        if not page.is_file():
            return HTMLResponse("<h1>pixelray</h1><p>The web client is not built: run <code>make web</code>.</p>"
                                f"<p>Datasets: {', '.join(stores)}</p>", status_code=503)
        # The page's first API answers come with it (`boot_script`): the list of datasets and
        # the first one's manifest, which the page would otherwise ask for one after the other.
        # (Not the TF presets: with them here too, the page's first view came later on a 2-core
        # machine with a software GPU, its GL context then being made while its worker starts.)
        html = page.read_text(encoding="utf-8")
        shown = listing(request)
        if shown is not None:
            first = shown[0]["name"] if shown else None
            meta = meta_of(first) if first is not None else None
            html = html.replace("</head>", boot_script(shown, {first: meta} if meta is not None else {}) + "</head>", 1)
        return HTMLResponse(html, headers={"Cache-Control": "no-store" if tokens is not None else "no-cache"})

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
    if (dist / "favicon.svg").is_file():
        # Browsers ask for /favicon.ico whatever the page links: the client's SVG icon answers both.
        for route in ("/favicon.svg", "/favicon.ico"):
            routes.append(Route(route, lambda request, f=dist / "favicon.svg": FileResponse(f, media_type="image/svg+xml",
                                                                                           headers={"Cache-Control": "public, max-age=86400"})))
    from starlette.middleware import Middleware
    from starlette.middleware.trustedhost import TrustedHostMiddleware

    middleware = []
    if cors_origins:
        from starlette.middleware.cors import CORSMiddleware

        middleware.append(Middleware(CORSMiddleware, allow_origins=list(cors_origins), allow_methods=["GET", "HEAD", "POST"],
                                     allow_headers=["Range", "If-None-Match", "Content-Type", "X-Pixelray-Client"],
                                     expose_headers=["Content-Length", "Content-Range", "ETag", "Accept-Ranges"], max_age=3600))
    if allowed_hosts and "*" not in allowed_hosts:
        middleware.append(Middleware(TrustedHostMiddleware, allowed_hosts=allowed_hosts))
    app = Starlette(routes=routes, middleware=middleware)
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
    `with Served(root) as url: ...`; Ctrl-C (SIGINT) stops it on exit. `python`: the
    interpreter whose pixelray serves (another environment's, to test an installed wheel)."""

    def __init__(self, root: str | os.PathLike, *extra: str, env: dict | None = None, python: str | os.PathLike | None = None,
                 cwd: str | os.PathLike | None = None):
        self.args = [str(python or sys.executable), "-m", "pixelray.cli", "serve", str(root), *extra]
        self.env, self.cwd = env, cwd

    def __enter__(self) -> str:
        import subprocess
        import time
        import urllib.request

        port = free_port("127.0.0.1", 20000 + os.getpid() % 20000)
        self.proc = subprocess.Popen([*self.args, "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env=self.env, cwd=self.cwd)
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


#: Seconds an idle keep-alive connection is kept open (uvicorn closes it after that).
KEEP_ALIVE_S = 5
#: Connections a server process handles at once; past that, new requests get 503 at once
#: instead of queueing without bound (backpressure; a client retries).
MAX_CONNECTIONS = 4096
#: How `serve --workers N` hands its settings to the worker processes it starts.
_ENV = "PIXELRAY_SERVE_APP"


def allowed_host_names(host: str, extra: list[str] | None) -> list[str]:
    """The `Host` names the server answers: the loopback names, the address it binds to (a
    specific one) and `extra` (`--allow-host`; `*`: any). A page of another site that a DNS
    rebinding points at the server's address sends its own name, and is refused."""
    names = ["localhost", "127.0.0.1", "[::1]"]
    if host not in ("0.0.0.0", "::", ""):
        names.append(host if ":" not in host else f"[{host}]")
    return names + [h for h in (extra or []) if h not in names]


def app_from_env():
    """The app of one worker process of `serve --workers N` (uvicorn imports this factory in
    each process it starts), from the settings `serve` put in the environment."""
    cfg = json.loads(os.environ[_ENV])
    _survive_clients()
    return create_app(cfg["root"], throttle=tuple(cfg["throttle"]) if cfg["throttle"] else None, allowed_hosts=cfg["allowed_hosts"],
                      cors_origins=cfg["cors_origins"], tokens=read_tokens(cfg["token_file"]) if cfg["token_file"] else None)


def serve(root: str | os.PathLike, *, host: str = "127.0.0.1", port: int = 8000, throttle: tuple[float, float] | None = None,
          volumes: dict[str, str | None] | None = None, compute_workers: int | None = None, workers: int = 1,
          allow_hosts: list[str] | None = None, cors_origins: list[str] | None = None, token_file: str | None = None) -> int:
    """Serve the stores at `root`. `volumes` maps store names to their source volumes (None:
    the path the store records) for on-demand view samples, cast on `compute_workers` threads;
    `workers` processes answer requests (stores are static bytes: every process serves them);
    `allow_hosts` adds `Host` names to the loopback ones; `cors_origins` lets pages of those
    origins read the server; `token_file` (`read_tokens`) puts the datasets behind bearer tokens."""
    import socket
    import threading

    import uvicorn

    stores = find_stores(root)
    if workers > 1 and volumes:
        raise PixelrayError("--workers > 1 serves stores only; on-demand view samples (--volume) need one process (--workers 1).")
    hosts = allowed_host_names(host, allow_hosts)
    tokens = read_tokens(token_file) if token_file else None
    # Checked here too: with --workers the apps are made in the worker processes.
    _check_token_names(tokens, stores, f"{token_file}:")
    _survive_clients()
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        # As uvicorn binds: a port whose last connections still linger (TIME_WAIT) is free.
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as e:
            raise PixelrayError(f"cannot listen on {host}:{port} ({e.strerror}); pass another --port.")
    shown = f"[{host}]" if ":" in host else host
    from .protocol import HeaderDeadlineProtocol

    opts = dict(host=host, port=port, log_level="warning", access_log=False, timeout_keep_alive=KEEP_ALIVE_S, limit_concurrency=MAX_CONNECTIONS,
                http=HeaderDeadlineProtocol)
    note = "" if "*" in hosts or host not in ("0.0.0.0", "::") else f"; answering Host {', '.join(hosts)} (add others with --allow-host)"
    if workers > 1:
        os.environ[_ENV] = json.dumps({"root": str(root), "throttle": list(throttle) if throttle else None, "allowed_hosts": hosts,
                                       "cors_origins": cors_origins, "token_file": str(Path(token_file).resolve()) if token_file else None})
        print(f"serving {', '.join(stores)} at http://{shown}:{port}/ on {workers} processes  (Ctrl-C stops){note}", flush=True)
        try:
            uvicorn.run("pixelray.server.app:app_from_env", factory=True, workers=workers, **opts)
        except KeyboardInterrupt:
            pass
        return 0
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
    app = create_app(root, throttle=throttle, ondemand=ondemand, allowed_hosts=hosts, cors_origins=cors_origins, tokens=tokens)
    server = uvicorn.Server(uvicorn.Config(app, **opts))
    extra = f"; view samples on demand for {', '.join(ondemand)}" if ondemand else ""
    print(f"serving {', '.join(stores)} at http://{shown}:{port}/  (Ctrl-C stops){extra}{note}", flush=True)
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
