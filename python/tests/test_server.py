"""`pixelray serve`: the API, store bytes with Range/ETag/cache headers, and path safety."""

import json
import subprocess
import sys
import time
import urllib.request

import pytest
from starlette.testclient import TestClient

import pixelray
from pixelray.server import Served, create_app


@pytest.fixture(scope="module")
def stores(tmp_path_factory, request):
    from conftest import blobs
    import numpy as np

    d = tmp_path_factory.mktemp("stores")
    np.save(d / "blobs.npy", blobs())
    for name in ("a", "b"):
        pixelray.build(str(d / "blobs.npy"), out=d / name, level=0, image_px=16, tile_px=8, progress=False)
    (d / "not_a_store").mkdir()
    (d / "secret.txt").write_text("top secret")
    return d


def test_api_lists_every_store_and_its_manifest(stores):
    c = TestClient(create_app(stores))
    ds = c.get("/api/datasets").json()
    assert [d["name"] for d in ds] == ["a", "b"]
    assert ds[0]["views"] == 12 and ds[0]["status"] == "complete" and ds[0]["image_px"] == 16
    # What chose ε (the default quality target) and the store's format.
    assert ds[0]["quality_db"] == 45.0 and ds[0]["format_version"] == 5 and 0.0025 <= ds[0]["epsilon"] <= 0.1
    m = c.get("/api/datasets/a").json()
    assert m["build"]["image_px"] == 16 and len(m["views"]) == 12
    assert c.get("/api/datasets/nope").status_code == 404
    assert "ct_bone" in c.get("/api/presets").json()


def _boot(html: str) -> dict | None:
    """The page's `pixelray-boot` element's JSON, or None where the page has none."""
    import re

    found = re.search(r'<script type="application/json" id="pixelray-boot">(.*?)</script>', html, re.S)
    return None if found is None else json.loads(found.group(1))


def test_the_page_comes_with_the_list_of_datasets_and_the_first_manifest(stores, tmp_path):
    from pixelray.server.app import TOKEN_COOKIE, BOOT_MANIFEST_BYTES, boot_script, read_tokens

    dist = tmp_path / "web"
    dist.mkdir()
    (dist / "index.html").write_text("<!doctype html><html><head><title>t</title></head><body></body></html>")
    c = TestClient(create_app(stores, web_dist=dist))
    r = c.get("/")
    assert r.status_code == 200 and r.headers["cache-control"] == "no-cache"
    boot = _boot(r.text)
    assert r.text.index('id="pixelray-boot"') < r.text.index("</head>")
    # The same answers as the API's: the page need not ask for them.
    assert boot["datasets"] == c.get("/api/datasets").json()
    assert boot["manifests"] == {"a": c.get("/api/datasets/a").json()}
    # Behind tokens: only what the page's token may read, and nothing without one.
    f = tmp_path / "tokens.json"
    f.write_text(json.dumps({"b": ["token-for-b-0123456789"]}))
    t = TestClient(create_app(stores, web_dist=dist, tokens=read_tokens(f)))
    r = t.get("/")
    assert _boot(r.text) is None and r.headers["cache-control"] == "no-store"
    t.cookies.set(TOKEN_COOKIE, "token-for-b-0123456789")
    boot = _boot(t.get("/").text)
    assert [d["name"] for d in boot["datasets"]] == ["b"] and list(boot["manifests"]) == ["b"]
    # No text of a store closes the element; a manifest too large for the page is left to the API.
    evil = {"volume": {"source": "</script><script>alert(1)</script>"}}
    el = boot_script([{"name": "x</script>"}], {"x": evil, "big": {"views": ["v" * BOOT_MANIFEST_BYTES]}})
    assert el.count("</") == 1 and el.endswith("</script>")
    assert _boot(el) == {"datasets": [{"name": "x</script>"}], "manifests": {"x": evil}}


def test_store_files_are_served_with_range_etag_and_immutable_cache(stores):
    c = TestClient(create_app(stores))
    whole = c.get("/stores/a/zarr.json")
    assert whole.status_code == 200 and json.loads(whole.content)["node_type"] == "group"
    assert "immutable" in whole.headers["cache-control"]
    assert whole.headers.get("content-encoding") is None
    etag = whole.headers["etag"]
    part = c.get("/stores/a/zarr.json", headers={"Range": "bytes=2-9"})
    assert part.status_code == 206 and part.content == whole.content[2:10]
    assert part.headers["content-range"] == f"bytes 2-9/{len(whole.content)}"
    assert c.get("/stores/a/zarr.json", headers={"If-None-Match": etag}).status_code == 304
    # A Range header that is no valid byte-range set is ignored: the whole file (RFC 9110 §14.2).
    for bad in ("bytes=5-2", "bytes=x-3", "bytes=", "lines=1-2", "bytes=-", "bytes=1-2,7-3"):
        r = c.get("/stores/a/zarr.json", headers={"Range": bad})
        assert r.status_code == 200 and r.content == whole.content, bad
    multi = c.get("/stores/a/zarr.json", headers={"Range": "bytes=0-1, 4-5"})
    assert multi.status_code == 206
    # A sharded chunk file reads back exactly.
    shard = next((stores / "a" / "views").glob("*/mm/c/0/0/0"))
    rel = shard.relative_to(stores / "a").as_posix()
    assert c.get(f"/stores/a/{rel}").content == shard.read_bytes()


@pytest.mark.parametrize("path", ["/stores/a/../secret.txt", "/stores/a/%2e%2e/secret.txt", "/stores/a/..%2fsecret.txt",
                                  "/stores/a/%2e%2e%2fsecret.txt", "/stores/a//etc/passwd", "/stores/a/.build.lock",
                                  "/stores/a/views", "/stores/zz/zarr.json", "/stores/a/%00", "/stores/a/..%5csecret.txt"])
def test_paths_outside_a_store_are_404(stores, path):
    c = TestClient(create_app(stores))
    r = c.get(path)
    assert r.status_code == 404, path
    assert b"top secret" not in r.content


def test_a_single_store_is_served_too(stores):
    c = TestClient(create_app(stores / "b"))
    assert [d["name"] for d in c.get("/api/datasets").json()] == ["b"]


def test_serve_cli_binds_loopback_prints_the_url_and_stops_on_ctrl_c(stores):
    srv = Served(stores)
    with srv as url:
        assert url in srv.first_line and url.startswith("http://127.0.0.1:")
        assert json.loads(urllib.request.urlopen(url + "api/datasets", timeout=5).read())[0]["name"] == "a"
    assert srv.proc.returncode == 0, srv.err
    assert "Traceback" not in srv.err


def test_serve_cli_refuses_a_path_that_holds_no_store(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pixelray.cli", "serve", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 2 and "neither a pixelray store" in r.stderr


def test_the_throttle_paces_bodies_at_the_given_bandwidth_and_latency(stores):
    app = create_app(stores, throttle=(8.0, 50.0))  # 1 MB/s, 50 ms
    c = TestClient(app)
    shard = next((stores / "a" / "views").glob("*/ls_counts/c/0/0"))
    rel = shard.relative_to(stores / "a").as_posix()
    t0 = time.perf_counter()
    r = c.get(f"/stores/a/{rel}")
    dt = time.perf_counter() - t0
    assert r.content == shard.read_bytes()
    assert dt >= 0.05 + len(r.content) / 1e6 * 0.9


def test_the_server_outlives_clients_that_hang_up_and_a_restart_takes_the_same_port(stores):
    """A client that sends a request and closes its socket before reading (or resets it) must
    not end `pixelray serve` (SIGPIPE); nor may more idle connections than its descriptor limit
    allowed when it started (1,024 here); and once stopped, the server starts again at once on
    the same port although its connections linger (the pre-check bind reuses the address)."""
    import resource
    import socket
    import struct
    from urllib.parse import urlparse

    srv = Served(stores)
    with srv as url:
        host, port = urlparse(url).hostname, urlparse(url).port
        for i, path in enumerate(("/api/datasets", "/api/presets", "/api/datasets/a", "/") * 75):
            s = socket.create_connection((host, port))
            if i % 2:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # a reset
            s.sendall(f"GET {path} HTTP/1.1\r\nHost: {host}\r\n\r\n".encode())
            s.close()
            assert srv.proc.poll() is None, f"the server ended ({srv.proc.returncode}) after {i + 1} clients hung up"
        assert json.loads(urllib.request.urlopen(url + "api/datasets", timeout=10).read())[0]["name"] == "a"
        # Answers the server closes first (HTTP/1.0): their connections linger on its port.
        for _ in range(20):
            with socket.create_connection((host, port)) as s:
                s.sendall(b"GET /api/presets HTTP/1.0\r\n\r\n")
                while s.recv(65536):
                    pass
    assert srv.proc.returncode == 0 and "Traceback" not in srv.err, srv.err
    # This process may hold more sockets than the server started with (its soft limit is raised
    # to the hard one); the server starts with 1,024, or half the hard limit where that is less.
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    cap = 1 << 20 if hard == resource.RLIM_INFINITY else hard
    resource.setrlimit(resource.RLIMIT_NOFILE, (min(cap, 8192), hard))
    low = min(1024, min(cap, 8192) // 2)

    def low_limit():
        resource.setrlimit(resource.RLIMIT_NOFILE, (low, resource.getrlimit(resource.RLIMIT_NOFILE)[1]))
    r = subprocess.Popen([*srv.args, "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=low_limit)
    try:
        line = r.stdout.readline()
        assert f":{port}/" in line, (line, r.stderr.read() if r.poll() is not None else "")
        for _ in range(100):
            try:
                urllib.request.urlopen(url + "api/datasets", timeout=2)
                break
            except OSError:
                time.sleep(0.05)
        idle = [socket.create_connection((host, port)) for _ in range(low + 76)]
        try:
            assert json.loads(urllib.request.urlopen(url + "api/datasets", timeout=10).read())[0]["name"] == "a"
        finally:
            for s in idle:
                s.close()
        assert r.poll() is None
    finally:
        r.send_signal(2)
        out, err = r.communicate(timeout=20)
    assert r.returncode == 0 and "Traceback" not in err, err


def test_connections_that_send_no_request_or_trickle_it_are_closed(stores):
    """A connection that sends nothing, or sends its headers a line a second (slowloris), held
    its descriptor for ever: enough of them starve the server. Each is closed once its
    headers are `HEADER_TIMEOUT_S` late, while the server answers others and keep-alive
    connections that send their next request in time stay open."""
    import http.client
    import select
    import socket
    from urllib.parse import urlparse

    from pixelray.server.protocol import HEADER_TIMEOUT_S

    srv = Served(stores)
    with srv as url:
        addr = (urlparse(url).hostname, urlparse(url).port)
        silent, trickle = socket.create_connection(addr), socket.create_connection(addr)
        keep = http.client.HTTPConnection(*addr, timeout=10)
        keep.connect()
        kept = keep.sock
        t0 = time.monotonic()
        trickle.sendall(b"GET /api/presets HTTP/1.1\r\n")
        trickle_at = silent_at = None
        while (trickle_at is None or silent_at is None) and time.monotonic() - t0 < HEADER_TIMEOUT_S + 10:
            keep.request("GET", "/api/presets")
            r = keep.getresponse()
            assert r.status == 200 and r.read() and keep.sock is kept, "a keep-alive connection was closed"
            if trickle_at is None:
                try:
                    trickle.sendall(b"X-Slow: 1\r\n")
                except OSError:  # the second send after the server closed it
                    trickle_at = time.monotonic() - t0
            if silent_at is None and select.select([silent], [], [], 1.0)[0]:
                assert silent.recv(1) == b"", "the server sent something to a connection that asked nothing"
                silent_at = time.monotonic() - t0
        assert silent_at is not None and HEADER_TIMEOUT_S - 0.5 <= silent_at <= HEADER_TIMEOUT_S + 2, silent_at
        assert trickle_at is not None and HEADER_TIMEOUT_S - 0.5 <= trickle_at <= HEADER_TIMEOUT_S + 5, trickle_at
        for s in (silent, trickle, keep):
            s.close()
    assert srv.proc.returncode == 0 and "Traceback" not in srv.err, srv.err


def test_a_store_whose_metadata_is_gone_is_a_clear_404(tmp_path):
    """A store's root `zarr.json` removed while the server runs: its manifest is a 404 with a
    message, not 200 with an empty body."""
    from conftest import blobs
    import numpy as np

    np.save(tmp_path / "b.npy", blobs())
    pixelray.build(str(tmp_path / "b.npy"), out=tmp_path / "st" / "a", level=0, image_px=16, tile_px=8, progress=False)
    c = TestClient(create_app(tmp_path / "st"))
    assert c.get("/api/datasets/a").status_code == 200
    (tmp_path / "st" / "a" / "zarr.json").unlink()
    r = c.get("/api/datasets/a")
    assert r.status_code == 404 and "zarr.json" in r.json()["error"]


def test_a_link_inside_a_store_to_its_hidden_files_is_404(tmp_path):
    """Symlinks inside a store that lead to its build lock, partial views or source record are
    refused as the hidden files themselves are; one to a visible file of the store is served."""
    from conftest import blobs
    import numpy as np

    np.save(tmp_path / "b.npy", blobs())
    st = tmp_path / "st" / "a"
    pixelray.build(str(tmp_path / "b.npy"), out=st, level=0, image_px=16, tile_px=8, progress=False)
    (st / ".partial").mkdir(exist_ok=True)
    (st / ".partial" / "x").write_text("half a view")
    (st / ".build.lock").touch()
    for name, target in (("lock", ".build.lock"), ("part", ".partial/x"), ("src", ".source.json"), ("ok", "zarr.json")):
        (st / "views" / name).symlink_to(st / target)
    c = TestClient(create_app(tmp_path / "st"))
    for name in ("lock", "part", "src"):
        assert c.get(f"/stores/a/views/{name}").status_code == 404, name
    assert c.get("/stores/a/views/ok").content == (st / "zarr.json").read_bytes()


def test_a_loopback_server_answers_only_loopback_host_names(stores):
    """DNS rebinding: bound to loopback, `pixelray serve` refuses a request whose Host is
    another name (400) and answers localhost and 127.0.0.1."""
    srv = Served(stores)
    with srv as url:
        port = url.rstrip("/").rsplit(":", 1)[1]
        for host, ok in ((f"localhost:{port}", True), (f"127.0.0.1:{port}", True), (f"evil.example:{port}", False), ("evil.example", False)):
            req = urllib.request.Request(url + "api/datasets", headers={"Host": host})
            try:
                code = urllib.request.urlopen(req, timeout=10).status
            except urllib.error.HTTPError as e:
                code = e.code
            assert (code == 200) == ok and (ok or code == 400), (host, code)


def test_served_view_files_are_checked_against_their_manifest(stores, tmp_path):
    """A listed view file that is missing or resized is 500 with a sentence, never the 404 a
    Zarr reader takes for fill value; an unlisted (fill-value) chunk stays 404."""
    import shutil

    shutil.copytree(stores / "a", tmp_path / "a")
    g = tmp_path / "a" / "views" / "000000"
    files = json.loads((g / "zarr.json").read_text())["attributes"]["files"]
    chunk = next(k for k in files if "/c/" in k and k.startswith("ls_t"))
    c = TestClient(create_app(tmp_path / "a"))
    assert c.get(f"/stores/a/views/000000/{chunk}").status_code == 200
    (g / chunk).write_bytes((g / chunk).read_bytes()[:-1])
    r = c.get(f"/stores/a/views/000000/{chunk}")
    assert r.status_code == 500 and "damaged" in r.json()["error"]
    (g / chunk).unlink()
    r = c.get(f"/stores/a/views/000000/{chunk}")
    assert r.status_code == 500 and "missing" in r.json()["error"]
    assert c.get("/stores/a/views/000000/ls_t/c/99").status_code == 404


def test_tokens_guard_each_dataset_and_a_page_keeps_its_token_in_a_cookie(stores, tmp_path):
    from pixelray.server.app import TOKEN_COOKIE, read_tokens

    f = tmp_path / "tokens.json"
    f.write_text(json.dumps({"a": ["token-for-a-0123456789"], "*": ["admin-token-0123456789"]}))
    c = TestClient(create_app(stores, tokens=read_tokens(f)))
    assert c.get("/api/datasets").status_code == 401
    assert c.get("/api/datasets/a").status_code == 401 and c.get("/stores/a/zarr.json").status_code == 401
    a = {"Authorization": "Bearer token-for-a-0123456789"}
    assert [d["name"] for d in c.get("/api/datasets", headers=a).json()] == ["a"]
    assert c.get("/stores/a/zarr.json", headers=a).status_code == 200
    r = c.get("/stores/a/zarr.json", headers=a)
    assert r.headers["cache-control"].startswith("private")
    assert c.get("/stores/b/zarr.json", headers=a).status_code == 401
    assert c.get("/stores/b/zarr.json", headers={"Authorization": "Bearer admin-token-0123456789"}).status_code == 200
    assert c.get("/stores/a/zarr.json", headers={"Authorization": "Bearer token-for-a-012345678X"}).status_code == 401
    # A person opens /?token=T once: a cookie, and the address without it.
    r = c.get("/?token=token-for-a-0123456789&x=1", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/?x=1"
    cookie = r.headers["set-cookie"]
    assert cookie.startswith(f"{TOKEN_COOKIE}=token-for-a-0123456789") and "HttpOnly" in cookie and "SameSite=strict" in cookie
    c.cookies.set(TOKEN_COOKIE, "token-for-a-0123456789")
    assert c.get("/stores/a/zarr.json").status_code == 200 and c.get("/stores/b/zarr.json").status_code == 401
    for bad, says in (({"a": "short"}, "at least 16"), ({"nope": ["x" * 20]}, "not served"), ([], "JSON object")):
        f.write_text(json.dumps(bad))
        with pytest.raises(pixelray.PixelrayError, match=says):
            create_app(stores, tokens=read_tokens(f))


def test_cors_and_allowed_hosts_are_lists_the_operator_gives(stores):
    c = TestClient(create_app(stores, cors_origins=["https://viewer.example.org"], allowed_hosts=["testserver", "viewer.example.org"]))
    r = c.get("/stores/a/zarr.json", headers={"Origin": "https://viewer.example.org"})
    assert r.headers["access-control-allow-origin"] == "https://viewer.example.org" and "ETag" in r.headers["access-control-expose-headers"]
    r = c.get("/stores/a/zarr.json", headers={"Origin": "https://evil.example"})
    assert "access-control-allow-origin" not in r.headers
    pre = c.options("/stores/a/zarr.json", headers={"Origin": "https://viewer.example.org", "Access-Control-Request-Method": "GET",
                                                    "Access-Control-Request-Headers": "range"})
    assert pre.status_code == 200
    assert c.get("/api/datasets", headers={"Host": "evil.example"}).status_code == 400
    from pixelray.server.app import allowed_host_names

    assert allowed_host_names("0.0.0.0", None) == ["localhost", "127.0.0.1", "[::1]"]
    assert allowed_host_names("10.0.0.5", ["viewer.example.org"]) == ["localhost", "127.0.0.1", "[::1]", "10.0.0.5", "viewer.example.org"]


def test_serve_with_several_worker_processes_answers_every_client(stores):
    srv = Served(stores, "--workers", "2")
    with srv as url:
        assert "on 2 processes" in srv.first_line
        for _ in range(20):
            assert json.loads(urllib.request.urlopen(url + "api/datasets", timeout=10).read())[0]["name"] == "a"
        assert urllib.request.urlopen(url + "stores/a/zarr.json", timeout=10).status == 200
    r = subprocess.run([sys.executable, "-m", "pixelray.cli", "serve", str(stores), "--workers", "2", "--volume"], capture_output=True, text=True)
    assert r.returncode == 2 and "need one process" in r.stderr


def test_serve_killed_under_load_leaves_its_stores_whole_and_starts_again(stores):
    """SIGKILL of `pixelray serve` while clients fetch store files: the stores are unchanged
    (a server only reads them) and a new server on the same port answers at once."""
    import http.client
    import signal
    import threading
    from urllib.parse import urlparse

    from conftest import tree_digest

    before = tree_digest(stores / "a")
    files = [f.relative_to(stores / "a").as_posix() for f in sorted((stores / "a" / "views").rglob("*")) if f.is_file()]
    srv = Served(stores)
    got, stop, clients = [], threading.Event(), []
    url = srv.__enter__()  # not left by `with`: the server is killed, not stopped
    try:
        port = urlparse(url).port

        def fetch(k):
            while not stop.is_set():
                try:
                    with urllib.request.urlopen(f"{url}stores/a/{files[k % len(files)]}", timeout=5) as r:
                        got.append(len(r.read()))
                except (OSError, http.client.HTTPException):
                    pass  # the server was killed mid-answer (a reset, or an answer cut short: IncompleteRead)
                k += 7
        clients += [threading.Thread(target=fetch, args=(i,)) for i in range(8)]
        for c in clients:
            c.start()
        while len(got) < 200:
            assert srv.proc.poll() is None
            time.sleep(0.01)
        srv.proc.send_signal(signal.SIGKILL)
        assert srv.proc.wait(timeout=10) == -signal.SIGKILL
    finally:
        stop.set()
        for c in clients:
            c.join()
        if srv.proc.poll() is None:
            srv.proc.kill()
        srv.proc.communicate(timeout=10)
    assert tree_digest(stores / "a") == before
    r = subprocess.Popen([*srv.args, "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert f":{port}/" in r.stdout.readline()
        for _ in range(200):
            try:
                assert urllib.request.urlopen(url + "stores/a/zarr.json", timeout=2).status == 200
                break
            except OSError:
                time.sleep(0.05)
        else:
            raise AssertionError("the new server did not answer")
    finally:
        r.send_signal(signal.SIGINT)
        r.communicate(timeout=20)
    assert r.returncode == 0
