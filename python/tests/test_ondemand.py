"""On-demand view samples (`pixelray serve --volume`): a view between the samples equals a
build's of that direction, the queue (stale requests dropped, fairness, reuse), concurrent
clients over HTTP, and bad requests."""

import json
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
from starlette.testclient import TestClient

import pixelray
from conftest import real_volume
from pixelray.precompute import quality
from pixelray.precompute.build import base_epsilon_for
from pixelray.server import OnDemand, Served, create_app
from pixelray.store.format import ONDEMAND_BASE

BUILD = dict(image_px=64, tile_px=16, brick=32, epsilon=0.005, progress=False)


@pytest.fixture(scope="module")
def ct_stores(tmp_path_factory):
    """ct_head built at level 0 (the store served) and level 1 (the reference for directions
    between level 0's samples)."""
    src = real_volume("ct_head")
    d = tmp_path_factory.mktemp("ondemand")
    coarse = pixelray.build(src, out=d / "root" / "ct", level=0, **BUILD)
    fine = pixelray.build(src, out=d / "fine", level=1, **BUILD)
    return src, coarse, pixelray.open_store(fine)


@pytest.fixture
def served(ct_stores, tmp_path):
    """A fresh copy of the level-0 store (on-demand views are written into it)."""
    import shutil

    src, coarse, fine = ct_stores
    root = tmp_path / "root"
    shutil.copytree(coarse.parent, root)
    return src, root / "ct", fine


def _between(fine):
    """Level-1 views: none of them is a level-0 sample."""
    return [v for v in fine.views if v.level == 1]


def test_a_view_between_samples_equals_a_build_of_that_direction(served):
    src, store, fine = served
    od = OnDemand(store, src, threads=2)
    try:
        ref = _between(fine)[0]
        job = od.submit(list(ref.direction), list(ref.up), client="a")
        assert job["status"] in ("queued", "running")
        done = od.wait(job["job"])
        assert done["status"] == "done", done
        vid = done["view"]["id"]
        assert vid >= ONDEMAND_BASE and done["view"]["level"] == -1
    finally:
        od.close()
    st = pixelray.open_store(store)
    got = st.view(vid)
    assert got.direction == ref.direction and got.up == ref.up
    np.testing.assert_array_equal(got.mm(), ref.mm())
    for a, b in zip(got.ls(), ref.ls()):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(got.rls(), ref.rls()):
        np.testing.assert_array_equal(a, b)
    for mode in ("mip", "emission_absorption"):
        np.testing.assert_array_equal(pixelray.render(st, vid, mode=mode, tf="ct_bone"), pixelray.render(fine, ref.id, mode=mode, tf="ct_bone"))
    # The sample renders as any other: the MIP is not blank.
    assert np.nanmax(got.mm()[..., 1]) > 0.3


def test_a_view_of_a_store_with_an_epsilon_per_view_takes_its_neighbours_smallest(tmp_path):
    """A default (quality target) store's on-demand view is cast at the smallest ε of the stored
    views around it, with its base layer derived from that ε: it equals the view a build at that
    ε casts in that direction, and holds fewer knots than one at the store's smallest ε."""
    src = real_volume("ct_head")
    args = {k: v for k, v in BUILD.items() if k != "epsilon"}
    store = pixelray.build(src, out=tmp_path / "q.pri", level=1, **args)
    cal = pixelray.open_store(store).build_params["calibration"]
    own = quality.view_epsilons(cal)
    od = OnDemand(store, src, threads=2)
    try:
        edge = float(od.meta["build"]["angular_spacing_deg"][1][2])
        dirs = [tuple(float(c) for c in d) for d in pixelray._core.view_sphere("icosahedron", 2)[0][42:]]
        picks = sorted(((quality.neighbour_epsilon([-c for c in d], od.meta["views"], cal, edge), d) for d in dirs), reverse=True)
        e, d = picks[0]
        assert e is not None and e > min(own.values()) and e in own.values()
        assert od.epsilon_for([-c for c in d])[0] == e
        done = od.wait(od.submit([-c for c in d], None, client="a")["job"])
        assert done["status"] == "done", done
        vid = done["view"]["id"]
    finally:
        od.close()
    got = pixelray.open_store(store).view(vid)
    cam = list(got.direction), list(got.up)
    ref_store = pixelray.open_store(pixelray.build(src, out=tmp_path / "e.pri", level=1, **{**args, "epsilon": e, "base_epsilon": base_epsilon_for(e)}))
    low_store = pixelray.open_store(pixelray.build(src, out=tmp_path / "m.pri", level=1, **{**BUILD, "epsilon": min(own.values())}))
    for st, same in ((ref_store, True), (low_store, False)):
        od = OnDemand(st.path, src, threads=2)
        try:
            ref = od.wait(od.submit(*cam, client="a")["job"])["view"]["id"]
        finally:
            od.close()
        want = pixelray.open_store(st.path).view(ref)
        if same:
            np.testing.assert_array_equal(got.mm(), want.mm())
            for a, b in zip(got.ls(), want.ls()):
                np.testing.assert_array_equal(a, b)
        else:
            assert int(got.ls()[0].sum()) < int(want.ls()[0].sum())


def test_a_closer_sample_of_a_region_is_that_part_of_the_view_cast_at_a_higher_resolution(served, tmp_path):
    """`window` [full_px, x0, y0]: the store's 64 px of the view at 160 px, from (40, 72): the
    same MM-PRI and LS-PRI as a build at 160 px holds there, kept out of the store's views."""
    src, store, fine = served
    full = pixelray.open_store(pixelray.build(src, out=tmp_path / "full", level=0, **{**BUILD, "image_px": 160, "tile_px": 16}))
    # A view cast as such (not one derived from its antipode, whose rays are sampled from the other end).
    ref = [v for v in full.views if v.antipode_of is None][3]
    od = OnDemand(store, src, threads=2)
    try:
        job = od.submit(list(ref.direction), list(ref.up), client="a", window=[160, 40, 72])
        assert job["window"] == [160, 40, 72]
        done = od.wait(job["job"])
        assert done["status"] == "done" and done["view"]["window"] == [160, 40, 72], done
        # The same region again is that view; another region of the same view is not.
        again = od.submit(list(ref.direction), list(ref.up), client="b", window=[160, 40, 72])
        assert again["status"] == "done" and again["view"]["id"] == done["view"]["id"]
        other = od.submit(list(ref.direction), list(ref.up), client="c", window=[160, 41, 72])
        assert other["status"] in ("queued", "running")
        od.wait(other["job"])
        # A whole-view request at that direction is answered by the store's own sample, not a region.
        whole = od.submit(list(ref.direction), list(ref.up), client="d")
        assert "window" not in (whole.get("view") or {})
    finally:
        od.close()
    st = pixelray.open_store(store)
    vid = done["view"]["id"]
    assert vid in st.regions and vid not in {v.id for v in st.views} and st.regions[vid][1] == (160, 40, 72)
    got = st.view(vid)
    np.testing.assert_array_equal(got.mm(), ref.mm()[72:136, 40:104])
    (gc, gk), (rc, rk) = got.ls(), ref.ls()
    np.testing.assert_array_equal(gc, rc[72:136, 40:104])
    # The knots of each pixel (tile-major in each store): the same lists.
    from pixelray import _core

    def lists(counts, knots, n):
        order = _core.tile_order(n, 16)
        off = np.concatenate(([0], np.cumsum(counts.reshape(-1)[order], dtype=np.int64)))
        return {int(p): knots[off[i]:off[i + 1]] for i, p in enumerate(order)}

    a, b = lists(gc, gk, 64), lists(rc, rk, 160)
    for iy in range(0, 64, 7):
        for ix in range(0, 64, 5):
            np.testing.assert_array_equal(a[iy * 64 + ix], b[(iy + 72) * 160 + ix + 40])
    assert np.nanmax(got.mm()[..., 1]) > 0.3


@pytest.mark.parametrize("window, message", [
    ([64, 0, 0], "above this store's 64 px"),
    ([100000, 0, 0], "at most 16384"),
    ([160, 97, 0], "0..96"),
    ([160, 0, -1], "0..96"),
    ([160.5, 0, 0], "whole numbers"),
    ([160, 0], "whole numbers"),
    ("160,0,0", "whole numbers"),
])
def test_a_bad_window_gets_400(served, window, message):
    src, store, fine = served
    od = OnDemand(store, src, threads=1, start=False)
    try:
        c = TestClient(create_app(store.parent, ondemand={"ct": od}))
        r = _post(c, "ct", {"direction": [0, 0, 1], "window": window})
        assert r.status_code == 400 and message in r.json()["error"], r.text
        assert not od.queued
    finally:
        od.close()


def test_the_queue_drops_stale_requests_serves_clients_in_turn_and_reuses_views(served):
    src, store, fine = served
    dirs = [list(v.direction) for v in _between(fine)]
    od = OnDemand(store, src, threads=2, max_inflight=1, start=False)
    try:
        a1 = od.submit(dirs[0], client="a")
        a2 = od.submit(dirs[1], client="a")
        assert od.status(a1["job"])["status"] == "dropped", "a newer request of the same client drops the waiting one"
        b1 = od.submit(dirs[2], client="b")
        assert (a2["position"], b1["position"]) == (0, 1)
        # Another client asking for a direction being computed joins that job.
        near = np.array(dirs[1]) + 1e-4
        c1 = od.submit(list(near), client="c")
        assert c1["job"] == a2["job"]
        # A direction on a written sample is answered at once with it.
        geo = pixelray.open_store(store).views[3]
        hit = od.submit(list(geo.direction), client="a")
        assert hit["status"] == "done" and hit["view"]["id"] == geo.id
        # Client a moves on again: its job stays queued for client c, who wants it too.
        a3 = od.submit(dirs[3], client="a")
        assert od.status(a2["job"])["status"] == "queued"
        od.start()
        ends = [od.wait(j["job"]) for j in (a2, b1, a3)]
        assert [e["status"] for e in ends] == ["done"] * 3
        # b had never been served: its request ran before a's newer one.
        order = sorted(ends, key=lambda e: e["view"]["id"])
        assert [e["job"] for e in order[:2]] in ([a2["job"], b1["job"]], [b1["job"], a2["job"]])
        assert order[2]["job"] == a3["job"]
    finally:
        od.close()
    listed = pixelray.open_store(store).views
    ondemand = [v for v in listed if v.level == -1]
    assert len(ondemand) == 3 and len({v.id for v in ondemand}) == 3
    # The same direction asked again is the stored view, not a new one.
    od = OnDemand(store, src, threads=1)
    try:
        again = od.submit(dirs[0 + 1], client="z")
        assert again["status"] == "done" and again["view"]["id"] in {v.id for v in ondemand}
    finally:
        od.close()


def _get_json(url, data=None):
    req = urllib.request.Request(url, data=data, method="POST" if data is not None else "GET", headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.load(r)


def _post(c, name, body, **kw):
    return c.post(f"/api/datasets/{name}/views", content=body if isinstance(body, (bytes, str)) else json.dumps(body), **kw)


def test_concurrent_clients_over_http(served):
    src, store, fine = served
    od = OnDemand(store, src, threads=2)
    try:
        c = TestClient(create_app(store.parent, ondemand={"ct": od}))
        assert c.get("/api/datasets").json()[0]["ondemand"] is True
        dirs = [list(v.direction) for v in _between(fine)[4:6]]
        answers: dict = {}

        def ask(who, d):
            r = _post(c, "ct", {"direction": d, "client": who})
            assert r.status_code == 202, r.text
            job = r.json()["job"]
            for _ in range(600):
                s = c.get(f"/api/datasets/ct/views/{job}").json()
                if s["status"] not in ("queued", "running"):
                    answers[who] = s
                    return
                time.sleep(0.05)

        ts = [threading.Thread(target=ask, args=(w, d)) for w, d in zip("xy", dirs)]
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        assert {w: a["status"] for w, a in answers.items()} == {"x": "done", "y": "done"}
        m = c.get("/api/datasets/ct").json()
        assert m["ondemand"]["enabled"] is True
        assert sorted(v["id"] for v in m["ondemand"]["views"]) == sorted(a["view"]["id"] for a in answers.values())
        listing = c.get("/stores/ct/ondemand/zarr.json")
        assert listing.status_code == 200 and listing.headers["cache-control"] == "no-cache"
        vid = answers["x"]["view"]["id"] - ONDEMAND_BASE
        shard = c.get(f"/stores/ct/ondemand/{vid:06d}/mm/zarr.json")
        assert shard.status_code == 200 and "immutable" in shard.headers["cache-control"]
        assert c.get(f"/stores/ct/ondemand/.claim-{vid:06d}").status_code == 404
        # Where the source lives on the server is not for its clients.
        assert c.get("/stores/ct/.source.json").status_code == 404
        assert str(src.path) not in c.get("/api/datasets/ct").text and str(src.path) not in c.get("/stores/ct/zarr.json").text
    finally:
        od.close()


@pytest.mark.parametrize("body, message", [
    ({"direction": [0, 0, 0]}, "not all zero"),
    ({"direction": [1, 2]}, "three numbers"),
    ({"direction": "down"}, "three numbers"),
    ('{"direction": [NaN, 0, 1]}', "finite"),
    ({"direction": [0, 0, 1e400]}, "finite"),
    ({"direction": [0, 0, 1], "image_px": 4096}, "64 px"),
    ({"direction": [0, 0, 1], "up": [0, 0, 2]}, "parallel"),
    ({"direction": [0, 0, 1], "zoom": 2}, "unknown fields"),
    ({"up": [0, 0, 1]}, "direction"),
    ("[0, 0, 1]", "JSON object"),
    (b"\xff\xfe", "must be JSON"),
    ("[" * 100000, "must be JSON"),
])
def test_bad_requests_get_400_with_a_clear_message(served, body, message):
    src, store, fine = served
    od = OnDemand(store, src, threads=1, start=False)
    try:
        c = TestClient(create_app(store.parent, ondemand={"ct": od}))
        r = _post(c, "ct", body)
        assert r.status_code in (400, 413), r.text
        if r.status_code == 400:
            assert message in r.json()["error"]
        assert not od.queued
    finally:
        od.close()


def test_on_demand_is_off_without_a_volume_and_unknown_jobs_are_404(served):
    src, store, fine = served
    c = TestClient(create_app(store.parent))
    r = _post(c, "ct", {"direction": [0, 0, 1]})
    assert r.status_code == 404 and "--volume" in r.json()["error"]
    assert c.get("/api/datasets/ct").json()["ondemand"] == {"enabled": False, "views": []}
    assert _post(c, "nope", {"direction": [0, 0, 1]}).status_code == 404
    od = OnDemand(store, src, threads=1, start=False)
    try:
        c = TestClient(create_app(store.parent, ondemand={"ct": od}))
        assert c.get("/api/datasets/ct/views/12345").status_code == 404
    finally:
        od.close()


def test_serve_volume_from_the_recorded_source_end_to_end(served):
    src, store, fine = served
    d = list(_between(fine)[7].direction)
    server = Served(store.parent, "--volume", "--compute-workers", "2")
    with server as url:
        assert "on demand for ct" in server.first_line
        job = _get_json(url + "api/datasets/ct/views", json.dumps({"direction": d}).encode())
        for _ in range(600):
            s = _get_json(url + f"api/datasets/ct/views/{job['job']}")
            if s["status"] not in ("queued", "running"):
                break
            time.sleep(0.05)
        assert s["status"] == "done", s
        with pytest.raises(urllib.error.HTTPError) as e:
            _get_json(url + "api/datasets/ct/views", b'{"direction": [0, 0]}')
        assert e.value.code == 400 and "three numbers" in json.loads(e.value.read())["error"]
        e.value.close()
    st = pixelray.open_store(store)
    assert [v.id for v in st.views if v.level == -1] == [s["view"]["id"]]


def test_serve_volume_refuses_a_source_that_is_not_the_stores(served, tmp_path, capsys):
    from pixelray.cli import main

    src, store, fine = served
    other = tmp_path / "other.npy"
    np.save(other, np.zeros((8, 9, 10), np.float32))
    assert main(["serve", str(store.parent), "--volume", str(other)]) == 2
    err = capsys.readouterr().err
    assert "does not match the store" in err and "Traceback" not in err
    assert main(["serve", str(store.parent), "--compute-workers", "2"]) == 2
    assert "goes with --volume" in capsys.readouterr().err
