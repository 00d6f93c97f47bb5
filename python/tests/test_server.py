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
    assert ds[0]["quality_db"] == 45.0 and ds[0]["format_version"] == 4 and 0.0025 <= ds[0]["epsilon"] <= 0.1
    m = c.get("/api/datasets/a").json()
    assert m["build"]["image_px"] == 16 and len(m["views"]) == 12
    assert c.get("/api/datasets/nope").status_code == 404
    assert "ct_bone" in c.get("/api/presets").json()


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
