"""The golden cases in testdata/ reproduce through the bindings within their tolerances."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from pixelray import _core, registry

TESTDATA = Path(__file__).resolve().parents[2] / "testdata"
spec = importlib.util.spec_from_file_location("generate", TESTDATA / "generate.py")
generate = importlib.util.module_from_spec(spec)
spec.loader.exec_module(generate)

CASES = sorted(p.name for p in (TESTDATA / "cases").iterdir())


def test_goldens_exist():
    assert set(CASES) == set(generate.CASES)


def test_goldens_cover_every_mode():
    for name in CASES:
        case = json.loads((TESTDATA / "cases" / name / "case.json").read_text())
        assert case["modes"] == list(registry.MODES)


@pytest.mark.parametrize("name", CASES)
def test_case_reproduces(name):
    cdir = TESTDATA / "cases" / name
    case = json.loads((cdir / "case.json").read_text())
    tol = case["tolerance"]
    volume = np.load(cdir / "volume.npy")
    assert volume.ndim == 3 and max(volume.shape) <= 32
    views = generate.compute(case, volume)
    assert len(views) == len(case["views"])
    for k, v in enumerate(views):
        np.testing.assert_allclose(v["direction"], case["views"][k]["direction"], atol=1e-12)
        np.testing.assert_allclose(v["mm"], np.load(cdir / f"view{k}_mm.npy"), atol=tol["mm"], equal_nan=True)
        np.testing.assert_array_equal(v["ls_counts"], np.load(cdir / f"view{k}_ls_counts.npy"))
        np.testing.assert_allclose(v["ls_knots"], np.load(cdir / f"view{k}_ls_knots.npy"), atol=tol["ls_knots"])
        np.testing.assert_array_equal(v["rls_counts"], np.load(cdir / f"view{k}_rls_counts.npy"))
        np.testing.assert_allclose(v["rls_knots"], np.load(cdir / f"view{k}_rls_knots.npy"), atol=tol["rls_knots"])
        np.testing.assert_array_equal(v["rls_run_start"], np.load(cdir / f"view{k}_rls_run_start.npy"))
        for mode in case["modes"]:
            expect = np.load(TESTDATA / "render" / mode / f"{name}_view{k}.npy")
            assert expect.max() > 0, f"{name} view {k} {mode}: golden image is black"
            np.testing.assert_allclose(v[mode], expect, atol=tol[mode], err_msg=f"{name} view {k} {mode}")


def test_goldens_check_regenerates_and_finds_a_changed_golden(tmp_path, monkeypatch, capsys):
    """`make goldens-check` regenerates every golden elsewhere and compares: the committed ones
    pass; a golden render moved beyond its tolerance, or one missing, is reported."""
    assert generate.check() == 0
    import shutil
    copy = tmp_path / "testdata"
    for sub in ("cases", "render"):
        shutil.copytree(TESTDATA / sub, copy / sub)
    f = copy / "render" / "mip" / "blobs_view0.npy"
    a = np.load(f)
    a.flat[a.size // 2] += 0.01
    np.save(f, a)
    (copy / "cases" / "shell" / "view1_ls_counts.npy").unlink()
    monkeypatch.setattr(generate, "HERE", copy)
    assert generate.check() == 1
    err = capsys.readouterr().err
    assert "render/mip/blobs_view0.npy: differs" in err and "cases/shell/view1_ls_counts.npy: new, not committed" in err


def test_the_sample_choice_golden_is_the_core_s_and_render_view_s():
    """testdata/render/offsample/choice.json (the client's mirror is held to it) reproduces:
    the core's nearest samples and weights, which `render_view` takes too."""
    from pixelray import offsample
    golden = json.loads((TESTDATA / "render" / "offsample" / "choice.json").read_text())
    assert golden == generate.sample_choice()
    for q in golden["queries"]:
        near = _core.nearest_samples(golden["dirs"], q["direction"], q["k"])
        assert [i for i, _ in near] == [i for i, _ in q["near"]]
        assert offsample.blend_weights([a for _, a in near]) == q["weights"]
        assert abs(sum(q["weights"]) - 1) < 1e-12
