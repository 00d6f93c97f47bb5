"""docs/guide.md: every command of the user guide runs, in order, and does what the page says."""

import os
import re
import signal
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np

from pixelray.server.app import free_port

ROOT = Path(__file__).resolve().parents[2]
BLOCK = re.compile(r"^```(\w+)([^\n]*)\n(.*?)^```", re.S | re.M)


def _run(cmd: list[str], cwd: Path, env: dict) -> str:
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"{cmd[-1][:200]}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    assert "Traceback" not in r.stderr, r.stderr
    return r.stdout


def _wait_for(url: str, proc: subprocess.Popen) -> None:
    """Until the server that printed `url` answers there (it prints before it listens)."""
    import time

    deadline = time.monotonic() + 30
    while True:
        try:
            urllib.request.urlopen(url + "api/presets", timeout=2)
            return
        except OSError:
            assert proc.poll() is None and time.monotonic() < deadline, "pixelray serve did not answer"
            time.sleep(0.05)


def test_every_command_of_the_user_guide_runs(tmp_path):
    """The guide's `bash` and `python` blocks run in a fresh folder holding `samples/` (`text`
    blocks are shown, not run: the install is test_packaging's); a `serve` block is started and
    asked for its page and datasets, a `cluster` block's background processes are stopped at
    its end. Their images show something and the cluster's store equals the local one."""
    blocks = BLOCK.findall((ROOT / "docs" / "guide.md").read_text())
    assert {lang for lang, _, _ in blocks} <= {"bash", "python", "text"} and len(blocks) >= 6, [b[:2] for b in blocks]
    (tmp_path / "samples").symlink_to(ROOT / "samples")
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    ran = []
    for lang, tag, body in blocks:
        tag = tag.strip()
        if lang == "text":
            continue
        if lang == "python":
            out = _run([sys.executable, "-c", body], tmp_path, env)
        elif tag == "serve":
            port = free_port("127.0.0.1", 18000)
            cmd = body.strip().replace("--port 8000", f"--port {port}")
            proc = subprocess.Popen(["bash", "-c", f"exec {cmd}"], cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            try:
                line = proc.stdout.readline()
                url = f"http://127.0.0.1:{port}/"
                assert url in line, (line, proc.stderr.read() if proc.poll() is not None else "")
                _wait_for(url, proc)
                assert b"<html" in urllib.request.urlopen(url, timeout=10).read().lower()
                assert b'"name":"head"' in urllib.request.urlopen(url + "api/datasets", timeout=10).read()
            finally:
                proc.send_signal(signal.SIGINT)
                _, err = proc.communicate(timeout=20)
            assert proc.returncode == 0 and "Traceback" not in err, err
            out = line
        elif tag == "cluster":
            port = free_port("127.0.0.1", 18786)
            script = body.replace(":8786", f":{port}").replace("--port 8786", f"--port {port}")
            out = _run(["bash", "-euo", "pipefail", "-c", f"trap 'kill $(jobs -p) 2>/dev/null || true' EXIT\n{script}"], tmp_path, env)
        else:
            assert not tag, f"unknown block tag {tag!r}"
            out = _run(["bash", "-euo", "pipefail", "-c", body], tmp_path, env)
        ran.append((lang, tag, out))
    assert [t for _, t, _ in ran].count("serve") == 1 and [t for _, t, _ in ran].count("cluster") == 1

    from PIL import Image

    for png in ("head_ea.png", "head_mip.png", "head_between.png", "head.png", "side.png"):
        a = np.asarray(Image.open(tmp_path / png).convert("L"), dtype=float)
        assert a.shape == (128, 128) and a.std() > 10, (png, a.std())
    assert any(lang == "python" and "(128, 128, 4) [64, 64, 93]" in o for lang, _, o in ran), ran
    # The notebook's viewer: the trait set is read back, normalised.
    assert any(lang == "python" and "emission_absorption [1.0, 0.0, 0.0]" in o for lang, _, o in ran), ran
    # The cluster's store holds the same view arrays, byte for byte.
    local, cluster = tmp_path / "stores" / "head" / "views", tmp_path / "stores" / "head_cluster" / "views"
    files = sorted(p.relative_to(local) for p in local.rglob("*") if p.is_file() and p.name != "zarr.json")
    assert files and files == sorted(p.relative_to(cluster) for p in cluster.rglob("*") if p.is_file() and p.name != "zarr.json")
    assert all((local / f).read_bytes() == (cluster / f).read_bytes() for f in files)
