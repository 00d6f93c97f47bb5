"""The web client in headless Chromium: shaders against the Rust goldens, and end to end
against `pixelray serve` and the Rust reference render of the same view (web/test/browser_test.mjs)."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import pixelray
import pixelray.registry
from pixelray.render import to_rgb8
from pixelray.server import Served
from state_url import parse_hash

ROOT = Path(__file__).resolve().parents[2]
WEB = ROOT / "web"
DIST = ROOT / "python" / "pixelray" / "web"  # `make web` builds the client into the package


@pytest.fixture(scope="module")
def browser_run(tmp_path_factory):
    from conftest import DATA, REAL, blobs, real_volume

    assert (DIST / "index.html").is_file(), "the web client is not built (make web)"
    d = tmp_path_factory.mktemp("web")
    # A NIfTI in the patient's LPS frame (RAS affine diag(-1, -1, 1)): the page labels its edges.
    import nibabel

    lps = np.diag([-1.0, -1.0, 1.0, 1.0])
    nii = nibabel.Nifti1Image(np.ascontiguousarray(blobs((40, 44, 48)).transpose(2, 1, 0)), lps)
    nii.header.set_sform(lps, 1)
    nibabel.save(nii, d / "blobs.nii")
    stores = d / "stores"
    stores.mkdir()
    pixelray.build(str(d / "blobs.nii"), out=stores / "blobs", level=1, image_px=96, tile_px=32, ortho3=True, progress=False)
    # A copy with one flipped byte in every view's MM-PRI shard: the page must say so.
    import shutil

    shutil.copytree(stores / "blobs", stores / "corrupt")
    for f in (stores / "corrupt" / "views").glob("*/mm/c/0/0/0"):
        b = bytearray(f.read_bytes())
        b[len(b) // 3] ^= 0xFF
        f.write_bytes(bytes(b))
    # Two real stores for the modes' default images: a 16-bit CT and a float simulation, and for
    # MinIP the view whose ray minima vary most (rays that stay inside the object).
    defaults = []
    for name, kind in (("headsq", "ct_head"), ("fingers", "sim")):
        src, _ = REAL[kind]
        if not (DATA / src).exists():
            continue
        st = pixelray.open_store(pixelray.build(real_volume(kind), out=stores / name, level=0, image_px=96, tile_px=32, progress=False))
        spread = {v: np.std(mm[..., 0][mm[..., 0] <= mm[..., 1]]) for v in range(len(st.views)) for mm in [st.view(v).mm()]}
        defaults.append([name, max(spread, key=spread.get)])
    out = d / "out"
    out.mkdir()
    with Served(stores) as url:
        r = subprocess.run(["node", "test/browser_test.mjs", "--url", url, "--testdata", str(ROOT / "testdata"), "--out", str(out),
                            "--defaults", json.dumps(defaults)],
                           cwd=WEB, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    return res, out, pixelray.open_store(stores / "blobs")


def test_every_shader_matches_the_rust_goldens_in_both_texture_layouts(browser_run):
    res, _, _ = browser_run
    modes = set(pixelray.registry.MODES)
    assert {s["mode"] for s in res["shaders"]} == modes, "a mode without a GPU golden test"
    spline = [s for s in res["shaders"] if s["mode"] not in pixelray.registry.MM_MODES]
    assert {s["layout"] for s in spline} == {"compact", "tiled"}
    bad = [s for s in res["shaders"] if not s["ok"]]
    assert not bad, [(s["case"], s["view"], s["mode"], s.get("layout"), s["max_abs_error"], s["tolerance"]) for s in bad]


def test_off_sample_shaders_match_the_rust_goldens(browser_run):
    res, _, _ = browser_run
    got = {(s["kind"], s["mode"], s["slicing"]) for s in res["offsample"]}
    modes = list(pixelray.registry.MODES)
    want = {("lsi_slabs", "emission_absorption", None), ("mm_slabs", "mip", None), ("lsi_warp", "emission_absorption", None)}
    want |= {("mm_slabs_warp", m, None) for m in pixelray.registry.MM_MODES}
    want |= {("ortho3", m, sl) for m in modes for sl in ("axis", "view")}
    assert want <= got, f"off-sample shaders without a golden test: {sorted(want - got)}"
    bad = [s for s in res["offsample"] if not s["ok"]]
    assert not bad, [(s["case"], s["view"], s["mode"], s.get("layout"), s["max_abs_error"], s["tolerance"]) for s in bad]


def _canvas(out, name, n):
    px = np.frombuffer((out / name).read_bytes(), np.uint8).reshape(n, n, 4)
    return px[::-1, :, :3]  # readPixels rows are bottom-up


def _tf_of(st):
    """The TF the page rendered with: the window's grey ramp in a grey mode (web/src/ui/window.ts),
    else its points or preset (the client's 1024-entry table)."""
    if st["mode"] in pixelray.tf.GREY_MODES and st["int"] == "window" and "win" in st:
        return {**pixelray.tf.window_tf(*st["win"]).to_dict(), "table_size": 1024}
    return {"points": st["points"], "density_scale": 0.2, "table_size": 1024, "tie": st["tie"]} if st.get("points") else \
        {**pixelray.tf.TransferFunction.load(st["tf"]).to_dict(), "table_size": 1024}


def _reference(store, view, hash_):
    st = parse_hash(hash_)
    # The GPU renders the stored scalars: the reference's exact path (the CPU's default reads a
    # 16-bit store, as this float volume's is, on 256 levels).
    return to_rgb8(pixelray.render(store, view, mode=st["mode"], tf=_tf_of(st), lmip_threshold=st.get("thr", 0.5), exact_scalars=True))


def _reference_between(store, camera, method, hash_, sample=None):
    """The CPU reference of a camera between samples, by the method the page used (WARP in
    web/src/renderers/lsi.ts: 32 slabs, the nearest sample)."""
    from pixelray.offsample import render_view

    st = parse_hash(hash_)
    mode = st["mode"]
    img = render_view(store, direction=camera["direction"], up=camera["up"], method=method, mode=mode, tf=_tf_of(st), slabs=32, blend=1,
                      samples=None if sample is None else [sample], lmip_threshold=st.get("thr", 0.5), exact_scalars=True)
    return to_rgb8(img, 1.0 if mode == "absorption" else 0.0)


def test_first_image_equals_the_rust_render_of_the_same_view(browser_run):
    res, out, store = browser_run
    e = res["e2e"]
    n = e["image_px"]
    got = _canvas(out, "first.bin", n)
    ref = _reference(store, e["first_view"], e["hash"])
    assert got.max() > 0
    diff = np.abs(got.astype(int) - ref.astype(int))
    assert diff.max() <= 1, f"max difference {diff.max()}/255"


def test_a_tf_edit_changes_the_image_without_a_request(browser_run):
    res, out, store = browser_run
    e = res["e2e"]
    n = e["image_px"]
    first, edited = _canvas(out, "first.bin", n), _canvas(out, "edited.bin", n)
    assert e["requests_during_tf_edit"] == 0
    assert np.abs(first.astype(int) - edited.astype(int)).max() > 20
    ref = _reference(store, e["first_view"], e["edited_hash"])
    assert np.abs(edited.astype(int) - ref.astype(int)).max() <= 1


def test_rotating_fetches_and_shows_another_view_and_a_reload_reproduces_it(browser_run):
    res, out, store = browser_run
    e = res["e2e"]
    n = e["image_px"]
    assert e["rotated_view"] != e["first_view"]
    assert e["rotated_view"] in e["fetched_views"]  # fetched on the rotation, or prefetched as a neighbour before
    assert len(e["fetched_views"]) > 2  # the neighbours of the first view were prefetched
    # Far from every sample: the view itself, drawn from the orthogonal LS-PRIs.
    assert e["rotated_method"] == "ortho3_view"
    rotated = _canvas(out, "rotated.bin", n)
    ref = _reference_between(store, e["rotated_camera"], "ortho3_view", e["rotated_hash"])
    diff = np.abs(rotated.astype(int) - ref.astype(int))
    assert rotated.max() > 0 and diff.max() <= 2, f"max difference {diff.max()}/255"
    # Back on the sample, then reloaded from the URL: the sample's own image, twice. That view
    # is derived from its antipode (store format 3; the spline modes and drags below start there
    # too): the page mirrors the stored view as the core does.
    assert store.view(e["rotated_view"]).antipode_of is not None
    assert e["sampled_method"] == "sample"
    sampled = _canvas(out, "sampled.bin", n)
    assert np.abs(sampled.astype(int) - _reference(store, e["rotated_view"], e["rotated_hash"]).astype(int)).max() <= 1
    assert e["reloaded_view"] == e["rotated_view"]
    assert np.array_equal(_canvas(out, "reloaded.bin", n), sampled)
    assert e["page_errors"] == []
    assert (out / "screenshot.png").stat().st_size > 1000
    # Kept where a person can look at it (out/ is ignored by git).
    keep = ROOT / "out" / "web-e2e-screenshot.png"
    keep.parent.mkdir(exist_ok=True)
    keep.write_bytes((out / "screenshot.png").read_bytes())


#: Screenshots the e2e test writes that docs/web.md shows (`make docs-screenshots` copies them
#: from out/docs-screenshots/ into docs/img/): its name there, and the test's file.
DOC_SHOTS = {"volume-rendering.png": "default_headsq_emission_absorption.png", "mip-window.png": "default_headsq_mip.png",
             "tf-editor.png": "tf_editor.png", "zoomed.png": "zoomed.png", "narrow-window.png": "layout_400x800.png"}


def test_the_screenshots_for_the_user_guide_are_written(browser_run):
    """The pictures of docs/web.md come from this test's pages (1280×800, and 400×800), scaled to
    800 px wide for the repository; docs/web.md shows each of them."""
    from PIL import Image

    _, out, _ = browser_run
    keep = ROOT / "out" / "docs-screenshots"
    keep.mkdir(parents=True, exist_ok=True)
    guide = (ROOT / "docs" / "web.md").read_text()
    for name, src in DOC_SHOTS.items():
        if not (out / src).exists():
            pytest.skip(f"{src} was not written (shared data missing)")
        im = Image.open(out / src).convert("RGB")
        w = min(800, im.width)
        im.resize((w, round(im.height * w / im.width)), Image.LANCZOS).save(keep / name, optimize=True)
        assert np.asarray(Image.open(keep / name)).std() > 10, name
        assert f"img/{name}" in guide, f"docs/web.md does not show {name}"


def test_the_antipode_of_a_held_view_is_made_on_the_page_without_a_download(browser_run):
    res, out, store = browser_run
    e = res["e2e"]
    assert store.view(2).antipode_of == 1 and e["first_view"] == 1
    assert e["antipode_view"] == 2 and e["antipode_method"] == "sample"
    assert e["antipode_group_requests"] == 0
    got = _canvas(out, "antipode.bin", e["image_px"])
    ref = _reference(store, 2, e["antipode_hash"])
    assert got.max() > 0 and np.abs(got.astype(int) - ref.astype(int)).max() <= 1


def test_a_spline_mode_shows_the_view_s_mm_pri_then_its_base_layer_then_its_splines(browser_run):
    """Progressive delivery (store format 4): the MIP from the MM-PRI first, then the mode from
    the splines' base layer with part of the view's bytes, then from the whole splines."""
    p = browser_run[0]["e2e"]["progressive"]
    assert p["view"] in p["early"] and p["shown"] and not p["coarse_now"]
    assert 0 <= p["first"] <= p["own"] < p["full"]
    assert p["coarse_frames"] >= 1
    assert 0 < p["own_bytes"] < 0.9 * p["full_bytes"], p
    # The view goes alone: the neighbours' prefetches (and the orthogonal LS-PRIs) are asked for
    # once its whole splines are in, so as not to share its link.
    others = [r for r in p["requests"] if r["view"] != p["view"]]
    assert p["requests"][0]["view"] == p["view"] and len(others) >= 2, p["requests"]
    assert all(r["at"] >= p["full"] for r in others), (p["full"], p["requests"])
    # The view is asked for before the page makes its GL context (which holds the page's thread
    # for a long while on a software GPU), and the first image waits for neither more.
    marks = p["marks"]
    assert marks["manifest"] <= marks["first_request"] <= marks["context"] <= p["first"], marks
    # The list of datasets and the first one's manifest came with the page (server/app.py
    # `boot_script`): the page asked the API for neither.
    assert p["api"] == ["/api/presets"], p["api"]


def test_prefetches_give_way_to_a_view_the_user_turns_to(browser_run):
    """While slow prefetches are under way, a turn to a view not held cancels them: the view is
    shown with its whole splines, no error is shown, and the cancelled views are asked for again."""
    t = browser_run[0]["e2e"]["turn"]
    assert t["shown"] == t["target"] and t["error"] is None, t
    assert t["cancelled"] and t["target"] not in t["cancelled"], t
    asked = [r["view"] for r in t["after"]]
    assert asked[0] == t["target"] and set(t["cancelled"]) & set(asked[1:]), t


def test_spline_modes_on_the_gpu_equal_the_rust_render(browser_run):
    res, out, store = browser_run
    e = res["e2e"]
    n = e["image_px"]
    # The first spline mode fetches the view's splines; switching to the others needs nothing more.
    assert e["spline_modes"][0]["requests"] > 0
    assert all(m["requests"] == 0 for m in e["spline_modes"][1:]), e["spline_modes"]
    for m in e["spline_modes"]:
        st = parse_hash(m["hash"])
        assert st["mode"] == m["mode"]
        mode = m["mode"]
        ref = to_rgb8(pixelray.render(store, m["view"], mode=mode, tf=_tf_of(st), lmip_threshold=st["thr"], exact_scalars=True),
                      1.0 if mode == "absorption" else 0.0)
        got = _canvas(out, f"{mode}.bin", n)
        if mode == "absorption":
            # The canvas holds the premultiplied absorber; show it over white as the reference does.
            rgba = np.frombuffer((out / f"{mode}.bin").read_bytes(), np.uint8).reshape(n, n, 4)[::-1]
            got = (255 - rgba[..., 3:4].astype(int)).repeat(3, axis=2)
        assert got.max() > 0, mode
        diff = np.abs(got.astype(int) - ref.astype(int))
        assert diff.max() <= 2, f"{mode}: max difference {diff.max()}/255"


def test_dragging_between_samples_draws_every_frame_of_the_current_camera(browser_run):
    res, out, store = browser_run
    e = res["e2e"]
    n = e["image_px"]
    drag = e["drag"]
    methods = {(f["mode"], f["method"]) for f in drag}
    # Near the sample the slabs are warped; past the warp threshold the orthogonal LS-PRIs draw.
    assert {("emission_absorption", "lsi"), ("emission_absorption", "ortho3_view"), ("mop", "mm_slabs"), ("mop", "ortho3_view"),
            ("dsmip", "ortho3_view")} <= methods, methods
    # Every move drew its frame at once (a slab set finished between moves draws one more).
    assert all(f["drew"] == 1 for f in drag), [(f["mode"], f["step"], f["drew"]) for f in drag]
    for mode in ("emission_absorption", "mop", "dsmip"):
        fr = [f["frames"] for f in drag if f["mode"] == mode]
        assert fr == sorted(set(fr)), f"{mode}: frames out of order: {fr}"
    worst = {}
    for f in drag:
        got = _canvas(out, f"drag_{f['mode']}_{f['step']}.bin", n)
        sample = f["view"] if f["method"] in ("lsi", "mm_slabs") else None
        ref = _reference_between(store, {"direction": f["direction"], "up": f["up"]}, f["method"], f["hash"], sample)
        assert got.max() > 0
        d = np.abs(got.astype(int) - ref.astype(int))
        worst[(f["mode"], f["method"])] = max(worst.get((f["mode"], f["method"]), 0), int(d.max()))
        # Slab images are RGBA16F on the GPU: 32 slabs of half-float rounding add up on bright
        # pixels (up to 9/255 on one pixel of some drag positions since the quality target's
        # longer segments; p99 stays within 2).
        limit = 10 if f["method"] == "lsi" else 3
        msg = f"{f['mode']} step {f['step']} ({f['method']}): max difference {d.max()}/255, p99 {np.percentile(d, 99):.1f}"
        assert d.max() <= limit and np.percentile(d, 99) <= 2, msg
    print("drag frames, worst difference /255:", worst)


def test_a_corrupt_chunk_is_a_readable_message_on_the_page(browser_run):
    res, _, _ = browser_run
    msg = res["e2e"]["corrupt_error"]
    assert msg and ("checksum" in msg or "corrupt" in msg), msg


def test_status_messages_keys_screenshot_and_favicon(browser_run):
    """A dataset the URL names that does not exist is an alert naming it and the ones there
    are (dismissible); view files that fail to load are an alert that clears itself once the
    server answers again; an arrow key in a select is the select's; Esc closes the help; the
    screenshot is opaque; absorption is drawn over white; /favicon.ico is an icon."""
    e = browser_run[0]["e2e"]
    u = e["unknown_dataset"]
    assert u["role"] == "alert" and '"no_such_data"' in u["error"] and "blobs" in u["error"] and "corrupt" in u["error"], u
    assert e["unknown_dataset_dismissed"]
    assert e["server_down"] and "Trying again" in e["server_down"], e["server_down"]
    assert e["server_back"]["error"] is None and e["server_back"]["shown"] >= 0
    a = e["arrow_in_select"]
    assert a["after"]["dir"] == a["before"]["dir"] and a["after"]["mode"] != a["before"]["mode"], a
    assert e["help"] == {"shown": "block", "after_escape": "none"}
    assert e["screenshot_alpha"] == [255, 255]
    assert e["absorption_background"] == "rgb(255, 255, 255)"
    assert e["favicon"] == {"status": 200, "type": "image/svg+xml"}
    assert e["unlabelled"] == [], e["unlabelled"]
    o = e["overlay"]
    assert o["painted"] > 500 and o["same_box"], o
    assert "48 × 44 × 40 points" in o["facts"] and "float32" in o["facts"] and "level 1" in o["facts"], o["facts"]
    assert "x → L, y → P, z → S" in o["facts"] and "mm" in o["facts"], o["facts"]
    # The edges name the patient directions of the camera's right and up, as the CPU names them.
    from pixelray.offsample import patient_letters
    from pixelray import _core

    d = np.asarray(o["direction"], dtype=np.float64)
    cam = _core.camera([48, 44, 40], [1.0, 1.0, 1.0], list(d / np.linalg.norm(d)), None, 8)
    right, up = np.asarray(cam["right"]), np.asarray(cam["up"])
    assert o["edges"] == {"right": patient_letters(right), "left": patient_letters(-right), "top": patient_letters(up),
                          "bottom": patient_letters(-up)}, (o["edges"], right, up)


def test_the_readout_gives_the_angle_of_the_view_it_names(browser_run):
    r = browser_run[0]["e2e"]["readout"]
    assert f"view {r['shown']} " in r["text"] and f"{r['angle']:.1f}° from your direction" in r["text"], r


@pytest.mark.parametrize("i", range(4))
def test_the_layout_fits_the_window_at_four_sizes(browser_run, i):
    """At 1920×1080, 1280×800, 800×600 and 400×800 the image is square and takes most of the
    space the panel leaves (the panel is below it on a narrow window), the TF editor fits, and
    nothing is wider than the window."""
    res, out, _ = browser_run
    lay = res["e2e"]["layout"][i]
    (w, h), (cw, ch) = lay["size"], lay["canvas"]
    side = 0 if w <= 700 else min(540, max(280, 0.34 * w))
    room = min(w - side, h if w > 700 else min(w, 0.8 * h))
    assert cw == ch and 0.9 * room <= cw <= room, lay
    assert lay["wide"] == [] and lay["scroll_width"] <= w, lay
    assert 200 <= lay["tf_width"] <= 512, lay
    assert (out / f"layout_{w}x{h}.png").stat().st_size > 10_000


def test_a_drag_draws_reduced_frames_then_refines_the_resting_camera(browser_run):
    """Real pointer moves between samples: with the frame-time goal at 0 every off-sample frame
    is drawn at 1/8 of the resolution (and its input-to-frame latency recorded); when the
    pointer rests the camera is drawn again at full resolution, in bands, into exactly the image
    a whole frame gives."""
    d = browser_run[0]["e2e"]["drag_latency"]
    off = [f for f in d["frames"] if f["method"] in ("lsi", "mm_slabs", "ortho3_view")]
    assert len(off) >= 10, d["frames"]
    assert all(f["scale"] == 0.125 and f["ms"] >= 0 for f in off), off
    assert d["during"]["dragScale"] == 0.125
    assert d["method"] in ("lsi", "mm_slabs", "ortho3_view") and d["final"]["scale"] == 1, d
    assert d["refined_vs_whole"] == 0
    # A rotation builds no TF tables again: ortho3's are built once for the TF (each frame built
    # them, most of a reduced ortho3 frame's time in SwiftShader), the sample's not at all, and no
    # view is uploaded again. The pointer rests once mid-drag: the full-resolution refinement steps
    # at another length, whose emission-absorption table is built once; the reduced frames after
    # it use their own table again (each change of length built one, on a slow machine every move).
    before, after = d["work"]
    assert d["rest_refined"] >= 1
    assert any(f["method"] == "ortho3_view" for f in off), d["frames"]
    assert after["ortho3"]["builds"] - before["ortho3"]["builds"] <= 1, d["work"]
    assert after["sample"] == before["sample"] and after["mmUploads"] == before["mmUploads"], d["work"]


def test_a_tf_drag_on_a_sample_draws_reduced_frames_then_refines_the_sample(browser_run):
    """Dragging a TF point redrew the whole sample, tables and all, on every move (486 ms a
    frame at 512² in SwiftShader). Now each move's frame is reduced (the smallest scale with
    the frame-time goal at 0; emission–absorption from a draft pre-integration table) and the
    resting sample is drawn again whole, with the full table, into the image a whole frame gives."""
    d = browser_run[0]["e2e"]["tf_drag"]
    assert d["moved"] > 0, d
    on = [f for f in d["frames"] if f["method"] == "sample"]
    assert len(on) >= 4 and all(f["scale"] == 0.125 for f in on), d["frames"]
    assert d["during"]["method"] == "sample" and d["during"]["scale"] == 0.125, d["during"]
    assert d["refined_vs_whole"] == 0
    # The canvases redrawn while dragging are drawn on the CPU (ui/canvas2d.ts): as GPU commands
    # they held up the next input by tens of ms a frame in SwiftShader.
    assert d["cpu_canvases"] == {"tf": True, "overlay": True, "sphere": True}, d["cpu_canvases"]


def test_the_wheel_zooms_about_the_cursor_at_device_resolution_and_the_url_keeps_it(browser_run):
    """Zoom is not a CSS scale of the image: the canvas is the screen's device pixels, the wheel
    keeps the image point under the cursor where it is, the zoom and centre are in the URL and a
    reload restores them; past two screen pixels per ray the page says so."""
    z = browser_run[0]["e2e"]["zoom"]
    c = z["canvas"]
    assert c["backing"] == round(c["w"] * c["dpr"]), c
    assert z["state"]["zoom"] > 4 and z["before"] == pytest.approx(z["after"], abs=2e-3), z
    assert "zoom=" in z["hash"] and "at=" in z["hash"]
    assert z["reloaded"]["zoom"] == pytest.approx(z["state"]["zoom"], abs=1e-3)
    assert z["reloaded"]["at"] == pytest.approx(z["state"]["at"], abs=1e-4)
    assert "screen pixels" in z["note"] and "resolution" in z["note"], z["note"]


def test_the_tf_editor_drags_any_point_shows_the_tf_s_colours_and_undoes(browser_run):
    """A point of zero opacity drags (before, such points sat under the colour strip and a press
    opened the colour picker); the strip is the TF's interpolated colour at every column; Ctrl+Z
    and Ctrl+Shift+Z undo and redo the drag; Tab selects the next point and arrows move it;
    numeric entry sets the selected point, an out-of-range value is marked invalid and not used,
    as is a negative density; reset gives the preset back."""
    t = browser_run[0]["e2e"]["tf_editor"]
    start, i = t["start"]["points"], t["zero"]
    assert start[i][4] == 0
    moved = t["dragged"]["points"][i]
    assert t["dragged"]["selected"] == i and moved[4] > 0.05 and moved[0] > start[i][0], (start[i], moved)
    assert [p for k, p in enumerate(t["dragged"]["points"]) if k != i] == [p for k, p in enumerate(start) if k != i]
    for c in t["strip"]:
        assert max(abs(a - b) for a, b in zip(c["canvas"], c["tf"])) <= 2, c
    assert len({tuple(c["tf"]) for c in t["strip"]}) >= 8  # the strip blends, not a few flat bands
    assert t["undone"]["points"] == start and t["redone"]["points"] == t["dragged"]["points"]
    sel = t["tabbed"]["selected"]
    assert sel == t["redone"]["selected"] + 1
    assert t["keyed"]["points"][sel][4] == pytest.approx(min(1.0, t["tabbed"]["points"][sel][4] + 0.13), abs=1e-6)
    assert t["badAlpha"]["invalid"] == "true" and t["badAlpha"]["points"] == t["keyed"]["points"]
    assert t["goodAlpha"]["invalid"] == "false" and t["goodAlpha"]["points"][sel][4] == 0.5
    assert t["badDensity"] == {"invalid": "true", "density": 0.2}
    assert t["reset"]["points"] == start


#: A default image is "not blank" when, as the screen shows it (0..255 grey over the mode's
#: background), its spread is at least this and its mean at least MIN_MEAN away from the
#: background: before the window/level (issue 27), ct_bone gave average a mean of 0.5 and a
#: spread of 1.6 on the chest CT, and MinIP 0 and 0.
MIN_STD, MIN_MEAN = 8.0, 4.0


@pytest.mark.parametrize("ds", ["headsq", "fingers"])
def test_every_mode_s_default_image_is_not_blank(browser_run, ds):
    """The page's defaults (the grey modes on an automatic window, lmip's threshold from the
    view, absorption over white) show an image in every mode, on a 16-bit CT and a float
    simulation. MinIP shows only where rays stay inside the object (through air every minimum is
    the air's): it is held to the bounds at the view whose ray minima vary most, and where the
    default view's are all the same the page says so."""
    d = browser_run[0]["e2e"]["defaults"].get(ds)
    if d is None:
        pytest.skip(f"shared data for {ds} is not present")
    for mode in pixelray.registry.MODES:
        s = d[mode]
        if mode == "minip":
            assert ("MinIP" in s["hint"]) == (s["std"] < 1), s
            s = d["minip_inside"]
        away = 255 - s["mean"] if mode == "absorption" else s["mean"]
        assert s["std"] >= MIN_STD and away >= MIN_MEAN, (ds, mode, s)
    assert "&int=window" in d["mip"]["hash"] and "&win=" in d["mip"]["hash"], d["mip"]["hash"]


def test_a_listed_chunk_that_is_missing_is_refused_not_drawn_as_fill_value(browser_run):
    """The view's manifest lists its MM-PRI chunk; answered 404, the page says the store is
    damaged (zarrita alone would read the chunk as zeros and draw a black view)."""
    res, _, _ = browser_run
    msg = res["e2e"]["missing_error"]
    assert msg and "mm/c/0/0/0 is missing" in msg and "damaged" in msg, msg


@pytest.fixture(scope="module")
def ondemand_run(tmp_path_factory):
    """A level-0 store served with --volume (its recorded source), driven by the on-demand
    scenario of browser_test.mjs."""
    from conftest import blobs

    assert (DIST / "index.html").is_file(), "the web client is not built (make web)"
    d = tmp_path_factory.mktemp("web_ondemand")
    np.save(d / "blobs.npy", blobs((40, 44, 48)))
    stores = d / "stores"
    stores.mkdir()
    pixelray.build(str(d / "blobs.npy"), out=stores / "blobs", level=0, image_px=96, tile_px=32, progress=False)
    out = d / "out"
    out.mkdir()
    with Served(stores, "--volume", "--compute-workers", "2") as url:
        r = subprocess.run(["node", "test/browser_test.mjs", "--url", url, "--testdata", str(ROOT / "testdata"), "--out", str(out), "--only", "ondemand"],
                           cwd=WEB, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    return res["ondemand"], out, pixelray.open_store(stores / "blobs")


def test_the_page_asks_for_a_sample_where_it_stops_says_so_and_shows_it(ondemand_run):
    r, out, store = ondemand_run
    assert r["error"] is None and not r["page_errors"], r
    assert r["posts"] == 1, "one request where the user stopped"
    assert any(s.startswith("computing a view sample here") for s in r["state"]["said"]), r["state"]["said"]
    vid = r["shown"]
    assert vid in {v.id for v in store.views if v.level == -1} and r["method"] == "sample"
    n = 96
    got = _canvas(out, "ondemand.bin", n)
    ref = _reference(store, vid, r["hash"])
    assert got.max() > 0
    assert np.abs(got.astype(int) - ref.astype(int)).max() <= 1
    # Where the user stopped is where the sample looks from.
    cam = store.view(vid).direction
    assert np.dot(cam, parse_hash(r["hash"])["dir"]) > 0.9999  # the URL keeps 4 decimals
    print(f"on-demand: request to sample shown {r['request_to_shown_ms']} ms (96 px, blobs 48×44×40, headless Chromium)")


def test_zoomed_past_the_stores_resolution_the_page_draws_a_closer_sample_of_the_region(ondemand_run):
    """At 3.5× on the on-demand sample, resting: one request for the region in view (the
    store's 96 px of that view at 280 px, with a margin around what is seen), and its image as the
    Rust reference renders that region's sample; a turn off the sample drops it."""
    r, out, store = ondemand_run
    reg = r["region"]
    assert r["error"] is None and not r["page_errors"] and reg["shown"], r
    assert r["region_posts"] == 1
    full, x0, y0 = reg["window"]
    assert full == round(96 * 3.5 / 1.2) and (x0, y0) == (round(0.45 * full - 48), round(0.55 * full - 48))
    assert reg["id"] in store.regions and store.regions[reg["id"]][1] == (full, x0, y0)
    assert store.regions[reg["id"]][0].direction == store.view(r["shown"]).direction
    got = _canvas(out, "ondemand_region.bin", 96)
    ref = _reference(store, reg["id"], r["region_hash"])
    assert got.max() > 0 and np.abs(got.astype(int) - ref.astype(int)).max() <= 1
    assert "closer sample of this region (the view at 280 px)" in r["region_note"], r["region_note"]
    assert r["region_after_turn"] is False
    # Frames at rest over the region upload neither the region's sample nor the view's again.
    w0, w1 = r["region_work"]
    assert r["region_still_shown"] and w1 == w0, r["region_work"]
    print(f"closer sample: zoom to its image drawn {r['zoom_to_region_ms']} ms (96 px of the view at {full} px, blobs 48×44×40, "
          "headless Chromium; 300 ms of it the rest the page waits for)")


def test_another_client_reuses_the_on_demand_sample_without_asking(ondemand_run):
    r, _, _ = ondemand_run
    assert r["other_shown"] == r["shown"] and r["other_posts"] == 0
