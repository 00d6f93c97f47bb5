"""The notebook's viewer (python/pixelray/notebook.py): the example notebook runs, the viewer
answers its client's requests with the server's own app, `image()` renders what the store
renders, the traits check what they are given, and in JupyterLab in Chromium the widget shows
the client, fed through the kernel, and its traits follow the page and the page the traits
(web/test/notebook_test.mjs)."""

import json
import os
import shutil
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import traitlets

import pixelray
from pixelray.notebook import Viewer
from pixelray.offsample import render_view
from pixelray.server.app import free_port

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "pixelray.ipynb"


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    from conftest import blobs

    d = tmp_path_factory.mktemp("nb")
    np.save(d / "blobs.npy", blobs((40, 44, 48)))
    return pixelray.open_store(pixelray.build(str(d / "blobs.npy"), out=d / "blobs", level=0, image_px=64, tile_px=32, progress=False))


def _ask(viewer: Viewer, method: str, path: str, headers=None):
    """One request as the widget sends it, and the reply the viewer sends back."""
    got, done = [], threading.Event()
    viewer.send = lambda content, buffers=None: (got.append((content, bytes(buffers[0]) if buffers else b"")), done.set())
    viewer._on_msg(viewer, {"type": "request", "id": "t:1", "method": method, "path": path, "headers": headers or {}}, [])
    assert done.wait(10), "no reply"
    return got[0]


def test_the_viewer_answers_its_clients_requests_with_the_servers_app(store):
    v = pixelray.show(store)
    assert v.dataset == "blobs" and v._client_js and "<canvas id=\"view\"" in v._client_html
    (r, body) = _ask(v, "GET", "/api/datasets")
    assert r["id"] == "t:1" and r["status"] == 200 and [d["name"] for d in json.loads(body)] == ["blobs"]
    (r, body) = _ask(v, "GET", "/api/datasets/blobs")
    assert r["status"] == 200 and len(json.loads(body)["views"]) == len(store.views)
    f = next(p for p in (store.path / "views" / "000000").rglob("*") if p.is_file() and p.name != "zarr.json")
    (r, body) = _ask(v, "GET", "/stores/blobs/" + f.relative_to(store.path).as_posix())
    assert r["status"] == 200 and body == f.read_bytes() and r["headers"]["content-type"] == "application/octet-stream"
    # A range, as zarrita asks for part of a shard.
    (r, body) = _ask(v, "GET", "/stores/blobs/" + f.relative_to(store.path).as_posix(), {"Range": "bytes=2-9"})
    assert r["status"] == 206 and body == f.read_bytes()[2:10]
    assert _ask(v, "GET", "/stores/blobs/views/000000/nothing")[0]["status"] == 404
    assert _ask(v, "GET", "/stores/blobs/../../../etc/passwd")[0]["status"] in (400, 404)
    assert _ask(v, "GET", "/api/datasets/other")[0]["status"] == 404
    # It only reads: no on-demand view requests.
    assert _ask(v, "POST", "/api/datasets/blobs/views")[0]["status"] == 405


def test_image_renders_the_view_sample_on_a_sample_and_the_stores_warp_between(store):
    v = pixelray.show(store, mode="emission_absorption", tf="ct_bone")
    assert v.direction == pytest.approx(list(store.views[0].direction))
    on = v.image()
    assert np.array_equal(on.rgba, pixelray.render(store, 0, mode="emission_absorption", tf="ct_bone"))
    from PIL import Image

    import io

    png = np.asarray(Image.open(io.BytesIO(on._repr_png_())))
    assert np.array_equal(png, on.rgb8()) and png.std() > 5
    d = [0.3, 0.9, 0.2]
    between = v.image(direction=d, tf="soft_tissue")
    assert np.array_equal(between.rgba, render_view(store, direction=d, method="lsi", mode="emission_absorption", tf="soft_tissue"))
    mip = v.image(mode="mip", direction=d)
    assert np.array_equal(mip.rgba, render_view(store, direction=d, method="mm_slabs", mode="mip", tf="ct_bone"))
    # Absorption is drawn over white, as the CLI and the page draw it.
    ab = v.image(mode="absorption")
    assert ab.background == 1.0 and ab.rgb8().mean() > on.rgb8().mean()
    # A spline mode between samples needs the orthogonal LS-PRIs: said, not guessed.
    with pytest.raises(pixelray.PixelrayError, match="--ortho3"):
        v.image(mode="dsmip", direction=d)


def test_the_traits_refuse_what_the_client_cannot_show_and_read_the_tf_back(store):
    v = pixelray.show(store, tf={"points": [[0, 1, 1, 1, 0], [1, 1, 0, 0, 1]], "density_scale": 2.0})
    assert v.tf == "custom" and v.tf_points == [[0, 1, 1, 1, 0], [1, 1, 0, 0, 1]] and v.density == 2.0
    assert v.transfer_function.points == ((0, 1, 1, 1, 0), (1, 1, 0, 0, 1)) and v.transfer_function.density_scale == 2.0
    v.set_tf("grey_ramp")
    assert (v.tf, v.tf_points, v.density) == ("grey_ramp", [], None)
    assert v.transfer_function.points == pixelray.TransferFunction.load("grey_ramp").points
    # A preset with the page's density: that density, the preset's table and tie, and its render.
    v.set_tf("ct_bone")
    v.density = 0.05
    t, preset = v.transfer_function, pixelray.TransferFunction.load("ct_bone")
    assert (t.points, t.table_size, t.tie, t.density_scale) == (preset.points, preset.table_size, preset.tie, 0.05)
    assert np.array_equal(v.image(mode="emission_absorption").rgba,
                          pixelray.render(store, 0, mode="emission_absorption", tf={"points": [list(p) for p in preset.points], "density_scale": 0.05}))
    assert not np.array_equal(v.image(mode="emission_absorption").rgba, pixelray.render(store, 0, mode="emission_absorption", tf="ct_bone"))
    bad = (("mode", "nope"), ("tf", "nope"), ("direction", [0, 0, 0]), ("direction", [1, 2]), ("direction", [1, float("nan"), 0]),
           ("zoom", 0.1), ("zoom", 33.0), ("zoom", float("nan")), ("center", [0.5, 1.5]), ("center", [0.5]), ("density", -1.0),
           ("density", float("inf")))
    for name, value in bad:
        with pytest.raises(traitlets.TraitError):
            setattr(v, name, value)
    v.direction = [2, 0, 0]
    assert v.direction == [1.0, 0.0, 0.0]
    v.mode, v.zoom, v.center = "lmip", 4.0, [0.25, 0.75]
    assert (v.mode, v.zoom, v.center) == ("lmip", 4.0, [0.25, 0.75])


def _example_copy(tmp_path: Path) -> Path:
    """The example notebook in a folder beside `samples/`, as it sits in the repository."""
    (tmp_path / "examples").mkdir()
    shutil.copy(EXAMPLE, tmp_path / "examples" / EXAMPLE.name)
    (tmp_path / "samples").symlink_to(ROOT / "samples")
    return tmp_path / "examples" / EXAMPLE.name


def test_the_example_notebook_runs(tmp_path):
    import nbclient
    import nbformat

    nb_path = _example_copy(tmp_path)
    nb = nbformat.read(nb_path, as_version=4)
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(nb_path.parent)}}).execute()
    outs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outs if o.output_type == "error"]
    assert any("application/vnd.jupyter.widget-view+json" in o.get("data", {}) for o in outs)
    assert any(o.output_type == "stream" and o.text.startswith("emission_absorption ") for o in outs)
    import base64
    import io

    from PIL import Image

    pngs = [np.asarray(Image.open(io.BytesIO(base64.b64decode(o["data"]["image/png"])))) for o in outs if "image/png" in o.get("data", {})]
    assert len(pngs) == 2 and all(p.shape == (128, 128, 3) and p.std() > 10 for p in pngs)
    assert np.abs(pngs[0].astype(int) - pngs[1]).mean() > 5  # another mode, TF and direction


def test_jupyterlab_shows_the_viewer_fed_by_the_kernel_and_its_traits_follow_the_page(tmp_path):
    dist = ROOT / "python" / "pixelray" / "web" / "notebook"
    assert (dist / "client.js").is_file() and (dist / "widget.js").is_file(), "the notebook client is not built (make web)"
    nb_path = _example_copy(tmp_path)
    home = tmp_path / "jupyter"
    settings = home / "settings" / "@jupyterlab" / "apputils-extension"
    settings.mkdir(parents=True)
    (settings / "notification.jupyterlab-settings").write_text(json.dumps({"fetchNews": "false", "checkForUpdates": False}))
    env = dict(os.environ, JUPYTER_RUNTIME_DIR=str(home / "runtime"), JUPYTER_CONFIG_DIR=str(home / "config"),
               JUPYTERLAB_SETTINGS_DIR=str(home / "settings"), JUPYTERLAB_WORKSPACES_DIR=str(home / "workspaces"))
    port, token = free_port("127.0.0.1", 18900), "pixelray-test"
    cmd = [sys.executable, "-m", "jupyterlab", "--no-browser", "--ip", "127.0.0.1", "--port", str(port), f"--ServerApp.token={token}",
           f"--ServerApp.root_dir={tmp_path}", "--LabApp.expose_app_in_browser=True", "--ServerApp.port_retries=0"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-root")
    url = f"http://127.0.0.1:{port}/"
    out = tmp_path / "out"
    out.mkdir()
    log = tmp_path / "lab.log"
    with open(log, "w") as f:
        lab = subprocess.Popen(cmd, env=env, stdout=f, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                urllib.request.urlopen(f"{url}api/status?token={token}", timeout=2)
                break
            except OSError:
                assert lab.poll() is None and time.monotonic() < deadline, "JupyterLab did not start: " + log.read_text()[-3000:]
                time.sleep(0.2)
        r = subprocess.run(["node", "test/notebook_test.mjs", "--url", url, "--token", token, "--notebook",
                            nb_path.relative_to(tmp_path).as_posix(), "--out", str(out)],
                           cwd=ROOT / "web", capture_output=True, text=True, timeout=480)
    finally:
        lab.terminate()
        try:
            lab.wait(20)
        except subprocess.TimeoutExpired:
            lab.kill()
    assert r.returncode == 0, r.stderr[-3000:] + "\n" + log.read_text()[-2000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    # Every cell ran in JupyterLab: the widget and both PNGs are there.
    flat = [k for cell in res["outputs"] for o in cell for k in o]
    assert "application/vnd.jupyter.widget-view+json" in flat and flat.count("image/png") == 2
    # 1. The client shows the view, in the mode the notebook set after showing it, with data that
    # came only through the kernel.
    first = res["first"]
    assert first["error"] == "" and first["state"]["mode"] == "emission_absorption" and first["state"]["dataset"] == "headsq"
    assert first["stats"]["std"] > 10, first["stats"]
    assert res["directRequests"] == [] and res["pageErrors"] == []
    assert res["kernelFirst"]["mode"] == "emission_absorption" and "mode=emission_absorption" in res["kernelFirst"]["state"]
    # 2. The rotation in the page is the kernel's direction.
    want = np.array(res["rotated"]["state"]["dir"])
    assert np.linalg.norm(want - np.array(res["kernelFirst"]["direction"])) > 0.1
    assert np.linalg.norm(np.array(res["kernelRotated"]["direction"]) - want) < 1e-3
    # 3. The mode set in the kernel is the page's, at the direction the user left it.
    after = res["afterSet"]
    assert res["setError"] == "" and after["error"] == "" and after["state"]["mode"] == "mip"
    assert np.linalg.norm(np.array(after["state"]["dir"]) - want) < 1e-3 and after["stats"]["std"] > 10
    assert after["state"]["zoom"] == 2.0 and after["state"]["at"] == [0.4, 0.55] and after["samePage"], after
    back = res["kernelAfterSet"]
    assert back["mode"] == "mip" and "zoom=2" in back["state"] and "at=0.4%2C0.55" in back["state"], back
    assert np.linalg.norm(np.array(back["direction"]) - want) < 1e-3
    from PIL import Image

    shot = np.asarray(Image.open(out / "widget.png").convert("L"), dtype=float)
    assert shot.shape[0] >= 500 and shot.std() > 10
