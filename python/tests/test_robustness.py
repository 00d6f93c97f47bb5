"""Bad input gets one sentence, a damaged store is found and repaired, never rendered wrong.

- every reader, on the seed corpus (testdata/fuzz/) and on Hypothesis mutations of valid
  files: a `PixelrayError` or a valid volume, nothing else;
- the TF and depth-function parsers on generated JSON: the same;
- a store whose files are mutated: an error naming the damage, or the undamaged image;
- each kind of store damage found by `verify`, refused by `render` and `info`, set aside by
  `verify --repair` and built again into a byte-identical store (also by a resumed build);
- `--overwrite` does not delete a store another build holds;
- internal errors end in one sentence and exit status 1 (the traceback only with --debug).
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as hs

import pixelray
from pixelray.cli import main
from pixelray.errors import PixelrayError
from pixelray.volume_io.base import Box

from conftest import ROOT, tree_digest

FUZZ = ROOT / "testdata" / "fuzz"
sys.path.insert(0, str(FUZZ))
from mutate import mutate  # noqa: E402
FUZZ_SETTINGS = settings(max_examples=60, deadline=10_000, derandomize=True, database=None,
                         suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def run(*args):
    return main([str(a) for a in args])


def read_all(path: Path, **options) -> np.ndarray | None:
    """Open `path` and read every voxel and the value range: the array, or None after a
    `PixelrayError`. Any other exception fails the test."""
    try:
        vol = pixelray.open_volume(path, **options)
        z, y, x = vol.shape
        a = vol.read(Box(0, z, 0, y, 0, x))
        vol.value_range
        return a
    except PixelrayError as e:
        assert str(e).startswith(str(path)) and "\n" not in str(e), str(e)
        return None


@pytest.mark.parametrize("name", sorted(p.name for p in (FUZZ / "bad").iterdir() if p.suffix != ".json"))
def test_each_damaged_seed_gives_one_sentence(name):
    # group.h5 holds one 3D dataset, inside the group named here instead of it.
    assert read_all(FUZZ / "bad" / name, **({"dataset": "grp"} if name == "group.h5" else {})) is None


@pytest.mark.parametrize("name", sorted(p.name for p in (FUZZ / "valid").iterdir()))
def test_each_valid_seed_reads_back(name):
    a = read_all(FUZZ / "valid" / name)
    want = (np.arange(8 ** 3).reshape(8, 8, 8) * 37 % 251).astype(np.uint8)
    # NIfTI and NRRD (pynrrd's default Fortran order) store (x, y, z): the seeds wrote the
    # (z, y, x) array as (i, j, k).
    assert a is not None and np.array_equal(a, want.transpose(2, 1, 0) if ".nii" in name or ".nrrd" in name else want)


MUTATIONS = hs.lists(hs.tuples(hs.integers(0, 3), hs.integers(0, 1 << 20), hs.integers(0, 255)), min_size=1, max_size=4)


@pytest.mark.parametrize("name", sorted(p.name for p in (FUZZ / "valid").iterdir()))
@FUZZ_SETTINGS
@given(cuts=MUTATIONS)
def test_mutated_volume_files_give_a_sentence_or_a_volume(name, cuts):
    """60 mutations (flipped, cut, inserted, deleted bytes) of each of the five valid seeds:
    300 cases per run, each a clear error or a volume."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / name
        p.write_bytes(mutate((FUZZ / "valid" / name).read_bytes(), cuts))
        read_all(p)


JSON = hs.recursive(hs.none() | hs.booleans() | hs.integers(-2**70, 2**70) | hs.floats(allow_nan=True) | hs.text(max_size=8),
                    lambda inner: hs.lists(inner, max_size=6) | hs.dictionaries(hs.text(max_size=12), inner, max_size=6), max_leaves=30)
TF_LIKE = hs.fixed_dictionaries({}, optional={
    "points": hs.lists(hs.lists(hs.floats(-0.5, 1.5) | hs.integers(-2, 2) | hs.just(float("nan")), min_size=0, max_size=6), max_size=6) | JSON,
    "table": hs.lists(hs.lists(hs.floats(-1, 2), min_size=3, max_size=5), max_size=5) | JSON,
    "density_scale": hs.floats(allow_nan=True) | hs.integers(-2**65, 2**65) | JSON,
    "table_size": hs.integers(-2**65, 2**65) | JSON, "tie": hs.sampled_from(["smaller", "larger", "x"]) | JSON,
    "kind": hs.sampled_from(["ramp", "exponential", "table", "x"]) | JSON, "density": hs.floats(allow_nan=True) | JSON,
})


@settings(max_examples=150, deadline=None, derandomize=True, database=None)
@given(spec=hs.one_of(TF_LIKE, JSON))
def test_generated_tf_and_depth_json_gives_a_sentence_or_a_model(spec):
    """150 generated documents, each parsed as a TF and as a depth function."""
    from pixelray.depth import DepthFunction
    from pixelray.tf import TransferFunction

    for load in (TransferFunction.load, DepthFunction.load):
        try:
            load(spec if isinstance(spec, dict) else {"points": spec})
        except PixelrayError:
            pass


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    d = tmp_path_factory.mktemp("robust")
    src = d / "v.npy"
    from conftest import blobs

    np.save(src, blobs((12, 14, 16)))
    out = pixelray.build(src, out=d / "s.pri", level=1, image_px=24, epsilon=0.01, ortho3=True, progress=False)
    return src, Path(out)


def _build_args(src, out):
    return ["build", src, "--out", out, "--level", 1, "--image-px", 24, "--epsilon", 0.01, "--ortho3", "--no-progress"]


@settings(max_examples=60, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(pick=hs.integers(0, 1 << 30), cuts=MUTATIONS)
def test_mutated_store_files_are_refused_or_render_the_same(store, pick, cuts):
    """60 mutations of one file of view 0: the render is refused with a sentence, or (the
    mutation changed nothing) the image is the undamaged one; never a wrong image."""
    _, out = store
    files = sorted(p for p in (out / "views" / "000000").rglob("*") if p.is_file())
    want = pixelray.render(out, 0, mode="emission_absorption", tf="ct_bone")
    with tempfile.TemporaryDirectory() as d:
        copy = Path(d) / "s.pri"
        shutil.copytree(out, copy)
        f = copy / files[pick % len(files)].relative_to(out)
        f.write_bytes(mutate(f.read_bytes(), cuts))
        try:
            got = pixelray.render(copy, 0, mode="emission_absorption", tf="ct_bone")
        except PixelrayError as e:
            assert "\n" not in str(e)
            return
        assert np.array_equal(got, want)


def _swap(a: Path, b: Path) -> None:
    tmp = a.with_name("swap")
    os.rename(a, tmp)
    os.rename(b, a)
    os.rename(tmp, b)


def _flip(f: Path) -> None:
    b = bytearray(f.read_bytes())
    b[len(b) // 2] ^= 0xFF
    f.write_bytes(bytes(b))


DAMAGE = {
    "deleted chunk": (lambda v: (v / "ls_s" / "c" / "0").unlink(), "ls_s/c/0 is missing"),
    "emptied chunk": (lambda v: (v / "mm" / "c" / "0" / "0" / "0").write_bytes(b""), "mm/c/0/0/0 holds 0 bytes"),
    "flipped byte": (lambda v: _flip(v / "ls_t" / "c" / "0"), "ls_t/c/0 was changed"),
    "edited zarr.json": (lambda v: (v / "ls_t" / "zarr.json").write_text((v / "ls_t" / "zarr.json").read_text().replace('"uint8"', '"int8"')),
                         "ls_t/zarr.json"),
    "added chunk": (lambda v: shutil.copy(v / "ls_s" / "c" / "0", v / "ls_s" / "c" / "7"), "ls_s/c/7 was not written by the build"),
    "swapped folders": (lambda v: _swap(v, v.with_name("000001")), "holds the data of view 1"),
}


@pytest.mark.parametrize("kind", list(DAMAGE))
def test_store_damage_is_found_refused_and_repaired(store, tmp_path, capsys, kind):
    src, out = store
    copy = tmp_path / "s.pri"
    shutil.copytree(out, copy)
    damage, says = DAMAGE[kind]
    damage(copy / "views" / "000000")
    capsys.readouterr()
    assert run("verify", copy) == 3
    text = capsys.readouterr().out
    assert says in text and ("2 damaged" if kind == "swapped folders" else "1 damaged") in text
    assert run("render", copy, "--view", 0, "--mode", "emission_absorption", "--out", tmp_path / "x.png") == 2
    assert "pixelray verify" in capsys.readouterr().err
    if kind != "flipped byte":
        # `info` runs the readers' cheap check (sizes, metadata, file lists); a flipped byte
        # inside a chunk is for the checksums, which `verify` and every read check.
        assert run("info", copy) == 3
        assert "DAMAGED" in capsys.readouterr().out
    assert run("verify", copy, "--repair") == 0
    assert (copy / ".damaged").is_dir() and not (copy / "views" / "000000").exists()
    assert not pixelray.open_store(copy).complete
    assert run(*_build_args(src, copy)) == 0
    assert run("verify", copy) == 0
    assert tree_digest(copy / "views") == tree_digest(out / "views") and not (copy / ".damaged").exists()


def test_a_resumed_build_rebuilds_damaged_views_and_ortho3(store, tmp_path):
    src, out = store
    copy = tmp_path / "s.pri"
    shutil.copytree(out, copy)
    (copy / "views" / "000001" / "ls_s" / "c" / "0").unlink()
    _flip(copy / "ortho3" / "x" / "s" / "c" / "0")
    with pytest.warns(UserWarning) as w:
        pixelray.build(src, out=copy, level=1, image_px=24, epsilon=0.01, ortho3=True, progress=False)
    said = " ".join(str(x.message) for x in w)
    assert "1 built views are damaged (1)" in said and "orthogonal LS-PRIs are damaged" in said
    assert tree_digest(copy / "views") == tree_digest(out / "views")
    assert tree_digest(copy / "ortho3") == tree_digest(out / "ortho3")


def test_verify_finds_a_missing_view_a_stray_folder_and_a_wrong_view_table(store, tmp_path, capsys):
    src, out = store
    copy = tmp_path / "s.pri"
    shutil.copytree(out, copy)
    shutil.rmtree(copy / "views" / "000004")
    shutil.copytree(copy / "views" / "000005", copy / "views" / "000099")
    capsys.readouterr()
    assert run("verify", copy) == 3
    text = capsys.readouterr().out
    assert "1 views are missing: 4" in text and "views/000099: a folder the view table does not name" in text
    root = json.loads((copy / "zarr.json").read_text())
    root["attributes"]["pixelray"]["views"][3]["direction"][0] += 0.5
    (copy / "zarr.json").write_text(json.dumps(root))
    assert run("verify", copy) == 3
    assert "view table is not the one its build parameters give" in capsys.readouterr().out


def test_overwrite_does_not_delete_a_store_another_build_holds(store, tmp_path, capsys):
    src, out = store
    copy = tmp_path / "s.pri"
    shutil.copytree(out, copy)
    with open(copy / ".build.lock", "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # what a build writing the store holds
        assert run(*_build_args(src, copy), "--overwrite") == 2
        assert "another build is writing this store" in capsys.readouterr().err
    assert tree_digest(copy / "views") == tree_digest(out / "views")
    assert not [p for p in tmp_path.iterdir() if "overwritten" in p.name]
    # Once free, --overwrite replaces it and leaves nothing of the old one beside it.
    assert run(*_build_args(src, copy), "--overwrite") == 0
    assert tree_digest(copy / "views") == tree_digest(out / "views")
    assert [p.name for p in tmp_path.iterdir()] == ["s.pri"]


def test_internal_errors_are_one_sentence_and_the_traceback_only_with_debug(monkeypatch, capsys, tmp_path):
    import pixelray.store.reader

    def boom(path):
        raise RuntimeError("an invariant broke")
    monkeypatch.setattr(pixelray.store, "open_store", boom)
    assert run("info", tmp_path) == 1
    err = capsys.readouterr().err
    assert "internal error: RuntimeError: an invariant broke" in err and "please report" in err and "Traceback" not in err
    assert run("--debug", "info", tmp_path) == 1
    assert "Traceback" in capsys.readouterr().err


@pytest.mark.parametrize("setup,args,says", [
    (lambda d: None, ["--scheduler", "nonsense://x"], "cannot connect to a Dask scheduler"),
    (lambda d: __import__("zarr").create_array(str(d / "v.zarr"), shape=(100000,) * 3, chunks=(64,) * 3, dtype="u1"), [], "more than pixelray reads"),
    (lambda d: __import__("zarr").create_array(str(d / "v.zarr"), shape=(2048, 2048, 300), chunks=(2048, 2048, 300), dtype="f4"), [], "re-chunk it"),
])
def test_inputs_that_would_hang_or_allocate_are_refused_first(tmp_path, capsys, setup, args, says):
    setup(tmp_path)
    src = tmp_path / "v.zarr" if (tmp_path / "v.zarr").exists() else FUZZ / "valid" / "v.npy"
    assert run("build", src, "--out", tmp_path / "s.pri", "--level", 0, "--image-px", 16, "--no-progress", *args) == 2
    assert says in capsys.readouterr().err


def test_a_huge_density_scale_renders_in_bounded_memory(store, tmp_path):
    """`density_scale` 1e6 once cached 2.3 GB of TF samples for the 2D pre-integration table."""
    _, out = store
    tf = tmp_path / "dense.json"
    tf.write_text(json.dumps({"points": [[0, 0, 0, 0, 0], [1, 1, 1, 1, 1]], "density_scale": 1e6}))
    # VmHWM: this process's peak (ru_maxrss would keep the forking pytest's peak across exec).
    code = ("import pixelray; from pixelray.tf import TransferFunction as T;"
            f"pixelray.render({str(out)!r}, 0, mode='emission_absorption', tf=T.load({str(tf)!r}));"
            "print(next(l.split()[1] for l in open('/proc/self/status') if l.startswith('VmHWM:')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert int(r.stdout.split()[-1]) < 600 * 1024  # KiB: under 600 MiB


KILL_CHILD = """
import os, signal, sys
import pixelray, pixelray._atomic, pixelray.store.shards, pixelray.store.writer
where, at = sys.argv[3], int(sys.argv[4])
mods = {"write_array": (pixelray.store.writer, "write_array"), "rename": (pixelray.store.writer.os, "rename"),
        "write_json": (pixelray._atomic, "write_json")}
mod, name = mods[where]
real, calls = getattr(mod, name), [0]
def dying(*a, **k):
    calls[0] += 1
    if calls[0] == at:
        os.kill(os.getpid(), signal.SIGKILL)
    return real(*a, **k)
setattr(mod, name, dying)
pixelray.build(sys.argv[1], out=sys.argv[2], level=1, image_px=24, epsilon=0.01, progress=False)
"""


def test_a_build_killed_at_twenty_seeded_points_resumes_into_a_byte_identical_store(store, tmp_path):
    """SIGKILL of `build` at 20 points drawn with a fixed seed (mid-array, at a view's
    publishing rename, at a root write): every run resumes the last, and the finished store
    equals an uninterrupted build byte for byte, with nothing left of the killed runs."""
    src, ref = store
    out = tmp_path / "s.pri"
    rng = np.random.default_rng(26)
    kills = 0
    for _ in range(20):
        where = str(rng.choice(["write_array", "write_array", "rename", "write_json"]))
        at = int(rng.integers(1, {"write_array": 60, "rename": 8, "write_json": 3}[where]))
        r = subprocess.run([sys.executable, "-c", KILL_CHILD, str(src), str(out), where, str(at)], capture_output=True, text=True)
        assert r.returncode in (0, -9), r.stderr[-2000:]
        kills += r.returncode == -9
        if r.returncode == 0:
            assert run("verify", out) == 0
            shutil.rmtree(out)  # finished before that point: start a new store for the next kill
    assert kills >= 15
    pixelray.build(src, out=out, level=1, image_px=24, epsilon=0.01, progress=False)
    assert run("verify", out) == 0
    assert tree_digest(out / "views") == tree_digest(ref / "views")
    assert not (out / ".partial").exists() and not (out / ".damaged").exists()


@settings(max_examples=80, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(parts=hs.lists(hs.sampled_from(["stores", "api", "datasets", "s.pri", "presets", "views", "000000", "mm", "c", "0", "zarr.json",
                                       ".build.lock", ".source.json", "..", "%2e%2e", "%00", "\u00e9", "x" * 300, ""]), min_size=1, max_size=6),
       method=hs.sampled_from(["GET", "HEAD", "POST", "OPTIONS", "PUT"]),
       rng=hs.none() | hs.text(alphabet="bytes=-0123456789, ", max_size=20),
       host=hs.sampled_from(["testserver", "evil.example", ""]), body=hs.binary(max_size=64))
def test_generated_http_requests_never_get_a_5xx_from_a_sound_store(store, parts, method, rng, host, body):
    """80 generated requests (paths, methods, Range and Host headers, bodies) against a sound
    store: every answer is below 500 (a 5xx here would be a crash, not a damaged file)."""
    from starlette.testclient import TestClient

    from pixelray.server import create_app

    c = TestClient(create_app(store[1].parent, allowed_hosts=["testserver"]))
    headers = {"Host": host, **({"Range": rng} if rng is not None else {})}
    r = c.request(method, "/" + "/".join(parts), headers=headers, content=body)
    assert r.status_code < 500, (parts, r.status_code, r.text[:200])
