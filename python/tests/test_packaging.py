"""The package as a user installs it: a wheel, into a clean virtual environment."""

import re
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np

import pixelray
from pixelray.server import Served

ROOT = Path(__file__).resolve().parents[2]


def test_the_wheel_carries_the_web_client_and_serves_it_from_a_clean_venv(tmp_path):
    """`pip install` of the wheel gives a `pixelray serve` with its browser client: the server
    looked for web/dist three folders above its own file, which only a source checkout has,
    and maturin packaged nothing of the client. The wheel is built as `make wheel` builds it,
    installed with its dependencies into a new venv, and run from a folder outside the checkout."""
    dist = ROOT / "python" / "pixelray" / "web"
    assert (dist / "index.html").is_file(), "the web client is not built (make web)"
    maturin = Path(sys.executable).parent / "maturin"
    r = subprocess.run([str(maturin), "build", "--release", "-q", "-o", str(tmp_path / "wheels")], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    wheel = next((tmp_path / "wheels").glob("pixelray-*.whl"))
    import zipfile

    names = set(zipfile.ZipFile(wheel).namelist())
    assert {"pixelray/web/index.html", "pixelray/web/notebook/client.js", "pixelray/web/notebook/widget.js"} <= names, sorted(names)[:40]
    subprocess.run([sys.executable, "-m", "venv", str(tmp_path / "venv")], check=True)
    py = tmp_path / "venv" / "bin" / "python"
    r = subprocess.run([str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check", str(wheel)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    where = subprocess.run([str(py), "-c", "import pixelray, pixelray.server.app as a; print(pixelray.__file__); print(a.WEB_DIST)"],
                           cwd=tmp_path, capture_output=True, text=True, check=True).stdout.split()
    assert all(Path(p).is_relative_to(tmp_path / "venv") for p in where), where
    # Without the notebook extra, the viewer says what to install.
    r = subprocess.run([str(py), "-c", "import pixelray; pixelray.show('x')"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode != 0 and "pip install 'pixelray[notebook]'" in r.stderr, r.stderr[-2000:]

    np.save(tmp_path / "v.npy", np.random.default_rng(0).random((16, 16, 16)).astype(np.float32))
    pixelray.build(str(tmp_path / "v.npy"), out=tmp_path / "stores" / "v", level=0, image_px=16, tile_px=8, progress=False)
    with Served(tmp_path / "stores", python=py, cwd=tmp_path) as url:
        page = urllib.request.urlopen(url, timeout=10).read().decode()
        scripts = re.findall(r'src="(/assets/[^"]+\.js)"', page)
        assert scripts, page[:400]
        for s in scripts:
            body = urllib.request.urlopen(url.rstrip("/") + s, timeout=10).read()
            assert body == (dist / s.lstrip("/")).read_bytes()
        assert b'"name":"v"' in urllib.request.urlopen(url + "api/datasets", timeout=10).read()
