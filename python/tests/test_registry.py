"""One registry: every language reads the core's names and defaults, none lists them by hand."""

import importlib.util
import json
import re
from pathlib import Path

import pixelray
from pixelray import _core, registry

ROOT = Path(__file__).resolve().parents[2]


def _generate():
    spec = importlib.util.spec_from_file_location("generate", ROOT / "testdata" / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_web_client_s_registry_is_the_core_s():
    """web/src/registry.json is what `make goldens` writes from the core now (not stale)."""
    gen = _generate()
    assert gen.REGISTRY_JSON.read_text() == gen.registry_json(), "web/src/registry.json is stale: run make goldens"
    assert json.loads(gen.REGISTRY_JSON.read_text()) == _core.registry()


def test_python_reads_the_names_and_defaults_from_the_core():
    r = _core.registry()
    assert registry.MODES == tuple(m["name"] for m in r["modes"])
    assert set(registry.MM_MODES) | set(registry.LS_MODES) == set(registry.MODES)
    import importlib
    import inspect
    render_mod = importlib.import_module("pixelray.render")
    assert render_mod.MODES == registry.MODES
    sig = inspect.signature(render_mod.render).parameters
    for k in ("lmip_threshold", "lmip_prominence", "integrator", "dsmip_tf", "use_rls", "preint_px"):
        assert sig[k].default == r["defaults"]["render"][k], k
    b = inspect.signature(pixelray.build).parameters
    for k in ("step_vox", "simplifier", "sampling", "tile_px"):
        assert b[k].default == r["defaults"]["build"][k], k
    # ε is chosen by the quality target unless given (the cast's own default is for experts).
    assert b["epsilon"].default is None and b["quality_db"].default is None and registry.DEFAULT_QUALITY_DB == 45.0
    from pixelray.depth import DepthFunction
    d = DepthFunction.load(None)
    assert (d.kind, list(d.params)) == (r["defaults"]["render"]["depth_kind"], r["defaults"]["render"]["depth_params"])


def _sources(patterns):
    skip = {"crates/pixelray-core/src/registry.rs", "python/tests/test_registry.py"}
    for pattern in patterns:
        for p in sorted(ROOT.glob(pattern)):
            rel = str(p.relative_to(ROOT))
            if rel not in skip and "node_modules" not in rel:
                yield rel, p.read_text()


#: Every source, tests and benchmarks included, and the product's own code (no tests: a test may
#: pass a default's value as its input).
EVERY = ("python/pixelray/**/*.py", "python/tests/*.py", "bench/*.py", "bench/*.mjs", "testdata/*.py", "web/src/**/*.ts", "web/test/*.mjs",
         "crates/**/*.rs")
PRODUCT = ("python/pixelray/**/*.py", "web/src/**/*.ts", "crates/*/src/**/*.rs")


def test_no_language_lists_the_modes_or_simplifiers_by_hand():
    """A line that quotes every MM mode, every spline mode or every simplifier but one is a
    hand-written copy of the registry; it must read `pixelray.registry` (Python),
    `web/src/registry.ts` or `registry.json` (the client, its tests and benches) instead."""
    groups = {"the MM modes": set(registry.MM_MODES), "the spline modes": set(registry.LS_MODES)}
    found = []
    for rel, text in _sources(EVERY):
        for i, line in enumerate(text.splitlines(), 1):
            quoted = set(re.findall(r"[\"']([a-z_]+)[\"']", line))
            hits = [what for what, ns in groups.items() if ns <= quoted]
            if len(quoted & set(registry.SIMPLIFIERS)) >= len(registry.SIMPLIFIERS) - 1:
                hits.append("the simplifiers")
            found += [f"{rel}:{i}: lists {what}: {line.strip()[:100]}" for what in hits]
    assert not found, "\n".join(found)


def test_the_product_writes_each_render_default_once():
    """The render defaults are written once, in the core (`Settings::new`, `DepthFunction`'s
    default); nowhere else in the product is one written as a literal beside its name."""
    r = registry.RENDER
    copies = [re.compile(rf"\b(lmip_threshold|lmipThreshold)\s*(:\s*(float|f32|f64)\s*)?=\s*{re.escape(repr(r['lmip_threshold']))}\b"),
              re.compile(rf"\b(lmip_prominence|lmipProminence)\s*(:\s*(float|f32|f64)\s*)?=\s*{re.escape(repr(r['lmip_prominence']))}\b"),
              re.compile(rf"\bnear\"?\s*:\s*{r['depth_params'][0]}\s*,\s*\"?far\"?\s*:\s*{r['depth_params'][1]}\b")]
    found = []
    for rel, text in _sources(PRODUCT):
        if rel.endswith(("/tests.rs", ".spec.ts")):
            continue
        # Inline Rust test modules come last in their file.
        text = text.split("\n#[cfg(test)]\nmod tests {")[0]
        for i, line in enumerate(text.splitlines(), 1):
            found += [f"{rel}:{i}: copies a default: {line.strip()[:100]}" for c in copies if c.search(line)]
    # The one place each is written.
    assert found == [], "\n".join(found)


def test_the_readme_s_api_signatures_and_modes_are_the_code_s():
    """Every `name(...)` signature the README gives for the API is the function's own: the
    same parameters, keyword-only where they are, with the same defaults; its mode list is the
    registry's."""
    import ast
    import importlib
    import inspect

    text = (ROOT / "README.md").read_text()
    funcs = {"build": pixelray.build, "render": importlib.import_module("pixelray.render").render, "render_view": pixelray.render_view}
    seen = set()
    for m in re.finditer(r"`(build|render|render_view)\((.*?)\)`", text, re.S):
        name, params = m.group(1), " ".join(m.group(2).split())
        if "=" not in params:
            continue  # a call in prose, not a signature
        tree = ast.parse(f"def {name}({params}): pass").body[0].args
        documented = {a.arg: None for a in tree.posonlyargs + tree.args}
        documented.update({a.arg: None for a in tree.kwonlyargs})
        defaults = dict(zip([a.arg for a in tree.args][len(tree.args) - len(tree.defaults):], tree.defaults))
        defaults.update({a.arg: d for a, d in zip(tree.kwonlyargs, tree.kw_defaults) if d is not None})
        sig = inspect.signature(funcs[name]).parameters
        assert list(documented) == list(sig), f"README {name}(): {list(documented)} != {list(sig)}"
        for p in sig.values():
            if p.default is not inspect.Parameter.empty:
                assert p.name in defaults and ast.literal_eval(defaults[p.name]) == p.default, f"README {name}(): {p.name}"
            assert (p.kind == p.KEYWORD_ONLY) == (p.name in {a.arg for a in tree.kwonlyargs}), f"README {name}(): {p.name}"
        seen.add(name)
    assert seen == set(funcs)
    modes = re.search(r"^Modes \(.*?\): (.*?)\n\n", text, re.S | re.M).group(1)
    mm, ls = modes.split("(from the MM-PRI);")
    assert re.findall(r"`([a-z_]+)`", mm) == list(registry.MM_MODES)
    assert re.findall(r"`([a-z_]+)`", ls.split("(from the")[0]) == list(registry.LS_MODES)


def test_the_architecture_names_every_core_module_and_no_gone_one():
    """ARCHITECTURE.md has one row per module of the core (a folder or a top-level file) and
    names each file of the split folders; a module it names in backticks exists."""
    text = (ROOT / "ARCHITECTURE.md").read_text()
    src = ROOT / "crates" / "pixelray-core" / "src"
    rows = {m.group(1) for m in re.finditer(r"^\| `core/src/([\w/.]+)` \|", text, re.M)}
    top = {p.name + ("/" if p.is_dir() else "") for p in src.iterdir() if p.name not in ("lib.rs", "error.rs")}
    assert top <= rows, f"modules without a row: {sorted(top - rows)}"
    assert rows <= top | {"pri/cast/", "render/emission_absorption/"}, f"rows of no module: {sorted(rows - top)}"
    for folder in ("render", "pri/cast", "render/emission_absorption", "pri"):
        row = re.search(rf"^\| `core/src/{folder}/` \|(.*)$", text, re.M).group(1)
        for f in (src / folder).glob("*.rs"):
            if f.stem not in ("mod", "tests") and f.stem not in {"absorption", "average", "dsmip", "dsmip_simple", "emission", "lmip", "mip", "mop", "minip"}:
                assert f"`{f.stem}" in row or f"`{f.name}" in row, f"{folder}/{f.name} is not in its ARCHITECTURE row"
