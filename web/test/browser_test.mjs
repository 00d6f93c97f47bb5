// Browser tests in headless Chromium (Debian's /usr/bin/chromium, driven by playwright-core;
// no browser is ever downloaded). Run by python/tests/test_web.py, which starts `pixelray serve`
// and checks the saved images against the Rust reference:
//   node test/browser_test.mjs --url http://127.0.0.1:PORT/ --testdata ../testdata --out DIR
// 1. shaders: every MM mode of every golden case rendered on the GPU into a float target must
//    match testdata/render/<mode>/ within the tolerance in case.json;
// 2. end to end: first image; a TF edit changes it with no network request; a rotation fetches
//    another view sample and shows the view between samples; spline modes; a drag away from a
//    sample, frame by frame; a reload from the page's URL gives the same image.
import { readFileSync, writeFileSync, readdirSync, mkdtempSync } from "node:fs";
import { join } from "node:path";
import { tmpdir } from "node:os";
import { chromium } from "playwright-core";

const arg = (k, d) => {
  const i = process.argv.indexOf(`--${k}`);
  return i > 0 ? process.argv[i + 1] : d;
};
const url = arg("url");
const testdata = arg("testdata");
// The core's modes (web/src/registry.json, written by `make goldens` from pixelray._core.registry()).
const REGISTRY = JSON.parse(readFileSync(new URL("../src/registry.json", import.meta.url), "utf8"));
const MM_MODES = REGISTRY.modes.filter((m) => m.reads === "mm").map((m) => m.name);
const LS_MODES = REGISTRY.modes.filter((m) => m.reads === "ls").map((m) => m.name);
const out = arg("out");
// `--only shaders` stops after the golden tests (quick shader work); `--only ondemand` runs only
// the on-demand scenario (a server started with --volume): stop between samples, see
// "computing…", then the new sample; a second client finds it in the manifest.
const only = arg("only", "all");
const results = { shaders: [], e2e: {} };

function readNpy(path) {
  const b = readFileSync(path);
  const hlen = b.readUInt16LE(8);
  const header = b.subarray(10, 10 + hlen).toString("latin1");
  const descr = /'descr':\s*'([^']+)'/.exec(header)[1];
  const shape = /'shape':\s*\(([^)]*)\)/.exec(header)[1].split(",").filter((s) => s.trim()).map(Number);
  const data = b.subarray(10 + hlen);
  const ab = data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength);
  const arr = descr === "<f4" ? new Float32Array(ab) : descr === "<u4" ? new Uint32Array(ab) : descr === "|u1" ? new Uint8Array(ab) : null;
  if (!arr) throw new Error(`${path}: dtype ${descr} not handled`);
  return { shape, data: arr };
}

const browser = await chromium.launchPersistentContext(mkdtempSync(join(tmpdir(), "pixelray-chromium-")), {
  executablePath: "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"],
});
try {
  if (only === "ondemand") {
    await onDemand();
    throw Object.assign(new Error("done"), { done: true });
  }
  // 1. Shader goldens.
  const page = await browser.newPage();
  await page.goto(new URL("harness.html", url).href);
  await page.waitForFunction(() => document.title === "harness ready");
  for (const name of readdirSync(join(testdata, "cases")).sort()) {
    const cdir = join(testdata, "cases", name);
    const c = JSON.parse(readFileSync(join(cdir, "case.json"), "utf8"));
    for (let k = 0; k < c.views.length; k++) {
      const mm = readNpy(join(cdir, `view${k}_mm.npy`));
      const n = mm.shape[0];
      // Empty pixels are NaN in the golden; the renderer's convention is min > max.
      const flat = Array.from(mm.data, (v, i) => (Number.isNaN(v) ? (i % 2 === 0 ? 1 : 0) : v));
      for (const mode of MM_MODES) {
        const expect = readNpy(join(testdata, "render", mode, `${name}_view${k}.npy`)).data;
        const got = await page.evaluate((job) => window.renderGolden(job), { mm: flat, n, tf: c.tf, mode });
        let worst = 0;
        for (let i = 0; i < expect.length; i++) worst = Math.max(worst, Math.abs(got[i] - expect[i]));
        results.shaders.push({ case: name, view: k, mode, max_abs_error: worst, tolerance: c.tolerance[mode], ok: worst <= c.tolerance[mode] });
      }
      for (const [mode, layout] of LS_MODES.flatMap((md) => [[md, "compact"], [md, "tiled"]])) {
        const counts = Array.from(readNpy(join(cdir, `view${k}_ls_counts.npy`)).data);
        const knots = Array.from(readNpy(join(cdir, `view${k}_ls_knots.npy`)).data);
        const ls = { counts, knots, tile_px: c.tile_px, diameter: c.diameter, preint_px: c.render.preint_px, preint_length: c.render.preint_length,
                     depth_kind: c.render.depth_kind, depth_params: c.render.depth_params, lmip_threshold: c.render.lmip_threshold, layout };
        const expect = readNpy(join(testdata, "render", mode, `${name}_view${k}.npy`)).data;
        const got = await page.evaluate((job) => window.renderGolden(job), { mm: flat, n, tf: c.tf, mode, ls });
        let worst = 0;
        for (let i = 0; i < expect.length; i++) worst = Math.max(worst, Math.abs(got[i] - expect[i]));
        results.shaders.push({ case: name, view: k, mode, layout, max_abs_error: worst, tolerance: c.tolerance[mode], ok: worst <= c.tolerance[mode] });
      }
    }
  }
  // 1b. Off-sample goldens (case.json "offsample"): slabs of view 0, their warps, ortho3 renders.
  results.offsample = [];
  for (const name of readdirSync(join(testdata, "cases")).sort()) {
    const cdir = join(testdata, "cases", name);
    const c = JSON.parse(readFileSync(join(cdir, "case.json"), "utf8"));
    const o = c.offsample;
    const k = o.source_view;
    const mm = readNpy(join(cdir, `view${k}_mm.npy`));
    const n = mm.shape[0];
    const source = { mm: Array.from(mm.data, (v, i) => (Number.isNaN(v) ? (i % 2 === 0 ? 1 : 0) : v)), counts: Array.from(readNpy(join(cdir, `view${k}_ls_counts.npy`)).data),
                     knots: Array.from(readNpy(join(cdir, `view${k}_ls_knots.npy`)).data), tile_px: c.tile_px, diameter: c.diameter,
                     direction: c.views[k].direction, up: c.views[k].up };
    const box = { dims: [...readNpy(join(cdir, "volume.npy")).shape].reverse(), spacing: c.spacing };
    const axes = ["x", "y", "z"].map((a) => ({ counts: Array.from(readNpy(join(cdir, `ortho3_${a}_counts.npy`)).data), knots: Array.from(readNpy(join(cdir, `ortho3_${a}_knots.npy`)).data) }));
    const base = { n, tf: c.tf, box, source, target: o.target, slabs: o.slabs, render: c.render, step: o.ortho3_step };
    const jobs = [["lsi_slabs", "emission_absorption", "lsi_slabs"], ["mm_slabs", "mip", "mm_slabs"], ["lsi_warp", "emission_absorption", "lsi_warp"],
                  ...MM_MODES.map((m) => ["mm_slabs_warp", m, `mm_slabs_warp_${m}`]),
                  ...["axis", "view"].flatMap((sl) => c.modes.map((m) => ["ortho3", m, `ortho3_${sl}_${m}`, sl]))];
    for (const [kind, mode, file, slicing] of jobs) {
      const expect = readNpy(join(testdata, "render", "offsample", `${name}_${file}.npy`)).data;
      const got = await page.evaluate((job) => window.renderOffsample(job), { ...base, kind, mode, slicing, axes: kind === "ortho3" ? axes : undefined });
      let worst = 0;
      let bad = 0;
      let at = -1;
      for (let i = 0; i < expect.length; i++) {
        // Empty MM slabs: ±inf in the reference, ±1e30 on the GPU.
        const e = Number.isFinite(expect[i]) ? expect[i] : Math.sign(expect[i]) * 1e30;
        const d = Math.abs(got[i] - e) / (Math.abs(e) >= 1e29 ? 1e30 : 1);
        if (d > worst) at = i;
        worst = Math.max(worst, d);
        if (got.length !== expect.length || !(d <= 1)) bad++;
      }
      const tol = o.tolerance[kind];
      if (!(worst <= tol)) writeFileSync(join(out, `offsample_${name}_${file}.json`), JSON.stringify(got));
      results.offsample.push({ case: name, kind, mode, slicing: slicing ?? null, max_abs_error: worst, worst_at: at, got: got[at], expected: expect[at], tolerance: tol, ok: worst <= tol && bad === 0 && got.length === expect.length });
    }
  }
  await page.close();
  if (only === "shaders") throw Object.assign(new Error("done"), { done: true });

  // 2. End to end.
  const e2e = await browser.newPage();
  const requests = [];
  e2e.on("request", (r) => requests.push(r.url()));
  const errors = [];
  e2e.on("pageerror", (e) => errors.push(String(e)));
  // Start exactly on a view sample (between samples the page shows warped or ortho3 images).
  const man = await (await fetch(new URL("api/datasets/blobs", url).href)).json();
  const startDir = man.views[1].direction.join(",");
  const t0 = Date.now();
  await e2e.goto(new URL(`#mode=mop&tf=ct_bone&dir=${startDir}`, url).href);
  await e2e.waitForFunction(() => document.body.dataset.view !== undefined || document.body.dataset.error !== undefined, null, { timeout: 60000 });
  const err = await e2e.evaluate(() => document.body.dataset.error);
  if (err) throw new Error(`the page shows an error: ${err}`);
  results.e2e.first_image_ms = Date.now() - t0;
  const first = await e2e.evaluate(() => ({ view: window.__pixelray.shownView(), px: window.__pixelray.readPixels(), state: window.__pixelray.state }));
  writeFileSync(join(out, "first.bin"), Buffer.from(first.px));
  results.e2e.first_view = first.view;
  results.e2e.hash = await e2e.evaluate(() => location.hash);
  results.e2e.image_px = Math.round(Math.sqrt(first.px.length / 4));
  await e2e.screenshot({ path: join(out, "screenshot.png") });

  const idle = () => e2e.waitForFunction(() => window.__pixelray.idle(), null, { timeout: 60000 });
  await idle(); // prefetches of the neighbours are done
  // A TF edit: new image, no request.
  const before = requests.length;
  await e2e.evaluate(() => window.__pixelray.setTfPoints([[0, 0, 0, 0, 0], [0.2, 1, 0.2, 0.1, 0.9], [1, 0.1, 0.3, 1, 0.3]]));
  await e2e.waitForTimeout(0);
  const edited = await e2e.evaluate(() => window.__pixelray.readPixels());
  writeFileSync(join(out, "edited.bin"), Buffer.from(edited));
  results.e2e.requests_during_tf_edit = requests.length - before;
  results.e2e.edited_hash = await e2e.evaluate(() => location.hash);

  // A rotation far from the samples: the nearest sample is fetched, and the view (between samples)
  // is drawn from the store's orthogonal LS-PRIs.
  await e2e.waitForFunction(() => window.__pixelray.ortho3Ready(), null, { timeout: 60000 });
  const shownBefore = first.view;
  const reqBefore = requests.length;
  await e2e.evaluate(() => window.__pixelray.rotate(1.2, 0.4));
  await e2e.waitForFunction((v) => window.__pixelray.shownView() !== v, shownBefore, { timeout: 60000 });
  results.e2e.rotated_view = await e2e.evaluate(() => window.__pixelray.shownView());
  results.e2e.requests_during_rotation = requests.length - reqBefore;
  results.e2e.fetched_views = await e2e.evaluate(() => window.__pixelray.fetchedViews());
  await idle();
  results.e2e.rotated_hash = await e2e.evaluate(() => location.hash);
  results.e2e.rotated_method = await e2e.evaluate(() => window.__pixelray.method());
  results.e2e.rotated_camera = await e2e.evaluate(() => window.__pixelray.camera());
  const rotated = await e2e.evaluate(() => window.__pixelray.readPixels());
  writeFileSync(join(out, "rotated.bin"), Buffer.from(rotated));
  // Back onto that sample.
  await e2e.evaluate((id) => window.__pixelray.goToView(id), results.e2e.rotated_view);
  await idle();
  results.e2e.sampled_method = await e2e.evaluate(() => window.__pixelray.method());
  writeFileSync(join(out, "sampled.bin"), Buffer.from(await e2e.evaluate(() => window.__pixelray.readPixels())));

  // Spline modes: the view's splines are fetched once and rendered on the GPU.
  const reqEa = requests.length;
  results.e2e.spline_modes = [];
  for (const mode of LS_MODES) {
    const r0 = requests.length;
    await e2e.evaluate((m) => window.__pixelray.setMode(m), mode);
    await e2e.waitForFunction(() => window.__pixelray.splinesShown(), null, { timeout: 60000 });
    await idle();
    writeFileSync(join(out, `${mode}.bin`), Buffer.from(await e2e.evaluate(() => window.__pixelray.readPixels())));
    results.e2e.spline_modes.push({ mode, view: await e2e.evaluate(() => window.__pixelray.shownView()), hash: await e2e.evaluate(() => location.hash),
                                    requests: requests.length - r0 });
  }
  results.e2e.requests_for_splines = requests.length - reqEa;

  // Dragging away from a sample: every move draws a frame of the current camera (warped slabs
  // near the sample, the orthogonal LS-PRIs beyond the warp threshold), saved with its camera.
  results.e2e.drag = [];
  for (const [mode, steps] of [["emission_absorption", 9], ["mop", 9], ["dsmip", 3]]) {
    await e2e.evaluate((id) => window.__pixelray.goToView(id), results.e2e.rotated_view);
    await e2e.evaluate((m) => window.__pixelray.setMode(m), mode);
    await idle();
    for (let i = 0; i < steps; i++) {
      const f = await e2e.evaluate(() => window.__pixelray.dragBy(0.012, 0.004));
      writeFileSync(join(out, `drag_${mode}_${i}.bin`), Buffer.from(await e2e.evaluate(() => window.__pixelray.readPixels())));
      results.e2e.drag.push({ mode, step: i, ...f, hash: await e2e.evaluate(() => location.hash), view: await e2e.evaluate(() => window.__pixelray.shownView()) });
      // Slab sets are made between frames: the next frames warp them once they are there.
      await e2e.waitForFunction(() => window.__pixelray.slabsIdle(), null, { timeout: 60000 });
    }
  }
  await e2e.evaluate((id) => window.__pixelray.goToView(id), results.e2e.rotated_view);
  await e2e.evaluate(() => window.__pixelray.setMode("mop"));
  await idle();

  // The antipode of the first view (store format 3: view 2 is derived from view 1, which the
  // page holds): made on the page, its stored group not fetched again.
  const reqAnti = requests.length;
  await e2e.evaluate((id) => window.__pixelray.goToView(id), 2);
  await idle();
  results.e2e.antipode_view = await e2e.evaluate(() => window.__pixelray.shownView());
  results.e2e.antipode_method = await e2e.evaluate(() => window.__pixelray.method());
  results.e2e.antipode_group_requests = requests.slice(reqAnti).filter((u) => u.includes("/views/000001/")).length;
  results.e2e.antipode_hash = await e2e.evaluate(() => location.hash);
  writeFileSync(join(out, "antipode.bin"), Buffer.from(await e2e.evaluate(() => window.__pixelray.readPixels())));
  await e2e.evaluate((id) => window.__pixelray.goToView(id), results.e2e.rotated_view);
  await idle();

  // Reload from the URL: the same image.
  await e2e.reload();
  await e2e.waitForFunction(() => document.body.dataset.view !== undefined, null, { timeout: 60000 });
  const again = await e2e.evaluate(() => ({ view: window.__pixelray.shownView(), px: window.__pixelray.readPixels() }));
  writeFileSync(join(out, "reloaded.bin"), Buffer.from(again.px));
  results.e2e.reloaded_view = again.view;
  results.e2e.page_errors = errors;
  await e2e.close();

  // Progressive delivery: a page opened in a spline mode draws the view's MM-PRI (a MIP) as
  // soon as it is decoded, then the mode from the splines' base layer, then from the whole.
  const prog = await browser.newPage();
  await prog.goto(new URL(`#mode=emission_absorption&tf=ct_bone&dir=${startDir}`, url).href);
  await prog.waitForFunction(() => window.__pixelray && window.__pixelray.fullModeImageMs() >= 0 && window.__pixelray.idle(), null, { timeout: 60000 });
  results.e2e.progressive = await prog.evaluate(() => ({ first: window.__pixelray.firstImageMs(), own: window.__pixelray.firstModeImageMs(),
                                                         full: window.__pixelray.fullModeImageMs(), own_bytes: window.__pixelray.firstModeImageBytes(),
                                                         full_bytes: window.__pixelray.fullModeImageBytes(), coarse_frames: window.__pixelray.coarseFrames(),
                                                         coarse_now: window.__pixelray.coarseShown(),
                                                         early: window.__pixelray.earlyViews(), view: window.__pixelray.shownView(),
                                                         shown: window.__pixelray.splinesShown(), requests: window.__pixelray.requestLog(),
                                                         marks: window.__pixelray.stats.marks,
                                                         api: performance.getEntriesByType("resource").map((e) => new URL(e.name).pathname)
                                                           .filter((p) => p.startsWith("/api/")) }));
  await prog.close();

  // Turning to a view not held while prefetches are under way (their files answered slowly): the
  // prefetches give way, the view arrives, and they are fetched again afterwards.
  {
    const group = (v) => v.antipode_of ?? v.id;
    const dotTo = (v) => v.direction.reduce((a, x, i) => a + x * man.views[1].direction[i], 0);
    const target = man.views.filter((v) => v.antipode_of == null && group(v) !== group(man.views[1]))
      .reduce((a, v) => (dotTo(v) < dotTo(a) ? v : a));
    const fast = new Set([group(man.views[1]), target.id].map((g) => `/views/${String(g).padStart(6, "0")}/`));
    const turn = await browser.newPage();
    await turn.route("**/stores/blobs/views/**", async (route) => {
      if (![...fast].some((g) => route.request().url().includes(g))) await new Promise((r) => setTimeout(r, 1500));
      await route.continue().catch(() => {}); // an aborted request is gone
    });
    await turn.goto(new URL(`#mode=emission_absorption&tf=ct_bone&dir=${startDir}`, url).href);
    await turn.waitForFunction(() => window.__pixelray && window.__pixelray.fullModeImageMs() >= 0
      && window.__pixelray.requestLog().filter((r) => r.view >= 0 && r.view !== window.__pixelray.shownView()).length >= 2, null, { timeout: 60000 });
    const before = await turn.evaluate(() => window.__pixelray.requestLog().length);
    await turn.evaluate((id) => window.__pixelray.goToView(id), target.id);
    await turn.waitForFunction((id) => window.__pixelray.shownView() === id && window.__pixelray.splinesShown() && !window.__pixelray.coarseShown(), target.id, { timeout: 60000 });
    const cancelled = await turn.evaluate(() => window.__pixelray.cancelledViews().slice());
    // A given-up view is asked for again once the target is in.
    if (cancelled.length) await turn.waitForFunction(([n, c]) => window.__pixelray.requestLog().slice(n).some((r) => c.includes(r.view)), [before, cancelled], { timeout: 60000 });
    results.e2e.turn = await turn.evaluate(([n, id]) => ({ target: id, shown: window.__pixelray.shownView(), cancelled: window.__pixelray.cancelledViews(),
                                                          after: window.__pixelray.requestLog().slice(n), error: document.body.dataset.error ?? null }), [before, target.id]);
    await turn.close();
  }

  // A corrupt store: the page shows a readable message, not a blank canvas.
  const bad = await browser.newPage();
  await bad.goto(new URL("#dataset=corrupt&mode=mip", url).href);
  await bad.waitForFunction(() => document.body.dataset.error !== undefined || document.body.dataset.view !== undefined, null, { timeout: 60000 });
  results.e2e.corrupt_error = await bad.evaluate(() => document.body.dataset.error ?? null);
  results.e2e.corrupt_error_visible = await bad.evaluate(() => getComputedStyle(document.getElementById("error")).display !== "none");
  await bad.close();

  // A chunk its view's manifest lists, answered 404 (a proxy or an object store in front of a
  // damaged store): the page refuses the view instead of drawing fill value.
  const gone = await browser.newPage();
  await gone.route("**/stores/blobs/views/*/mm/c/0/0/0", (route) => route.fulfill({ status: 404, body: "" }));
  await gone.goto(new URL("#dataset=blobs&mode=mip", url).href);
  await gone.waitForFunction(() => document.body.dataset.error !== undefined || document.body.dataset.view !== undefined, null, { timeout: 60000 });
  results.e2e.missing_error = await gone.evaluate(() => document.body.dataset.error ?? null);
  await gone.close();

  // Status and keys (issue 27): a dataset the URL names that does not exist; the server down,
  // then back; arrow keys in a select; Esc; an opaque screenshot; the favicon.
  const ux = await browser.newPage();
  await ux.goto(new URL("#dataset=no_such_data&mode=mip", url).href);
  await ux.waitForFunction(() => document.body.dataset.view !== undefined, null, { timeout: 60000 });
  results.e2e.unknown_dataset = await ux.evaluate(() => ({ error: document.body.dataset.error ?? null,
                                                           role: document.getElementById("error").getAttribute("role") }));
  await ux.click("#errorclose");
  results.e2e.unknown_dataset_dismissed = await ux.evaluate(() => document.body.dataset.error === undefined);
  const held = await ux.evaluate(() => window.__pixelray.shownView());
  // The server stops answering view files: a rotation to a view not yet fetched fails, then
  // works once the server answers again, and the banner goes.
  await ux.route("**/stores/blobs/views/**", (route) => route.abort("connectionrefused"));
  await ux.evaluate(() => document.activeElement.blur());
  for (let i = 0; i < 18 && held === (await ux.evaluate(() => window.__pixelray.shownView())); i++) await ux.keyboard.press("ArrowLeft");
  await ux.waitForFunction(() => document.body.dataset.error !== undefined, null, { timeout: 60000 });
  results.e2e.server_down = await ux.evaluate(() => document.body.dataset.error ?? null);
  await ux.unroute("**/stores/blobs/views/**");
  await ux.waitForFunction(() => document.body.dataset.error === undefined, null, { timeout: 90000 });
  results.e2e.server_back = await ux.evaluate(() => ({ error: document.body.dataset.error ?? null, shown: window.__pixelray.shownView() }));
  // An arrow key in the focused mode select changes the mode, not the camera.
  const inSelect = await ux.evaluate(() => ({ dir: window.__pixelray.direction(), mode: window.__pixelray.state.mode }));
  await ux.focus("#mode");
  await ux.keyboard.press("ArrowDown");
  results.e2e.arrow_in_select = { before: inSelect, after: await ux.evaluate(() => ({ dir: window.__pixelray.direction(), mode: window.__pixelray.state.mode })) };
  await ux.evaluate(() => document.activeElement.blur());
  await ux.keyboard.press("?");
  const helpShown = await ux.evaluate(() => getComputedStyle(document.getElementById("help")).display);
  await ux.keyboard.press("Escape");
  results.e2e.help = { shown: helpShown, after_escape: await ux.evaluate(() => getComputedStyle(document.getElementById("help")).display) };
  results.e2e.screenshot_alpha = await ux.evaluate(() => window.__pixelray.screenshotAlpha());
  // Accessibility: every control and canvas has a name (a label around it, aria-label or text).
  results.e2e.unlabelled = await ux.evaluate(() => [...document.querySelectorAll("input, select, textarea, canvas, button")].filter((el) => {
    if (el.getAttribute("aria-hidden") === "true") return false;
    return !(el.closest("label") || el.getAttribute("aria-label") || (el.tagName === "BUTTON" && el.textContent.trim()) || (el.id && document.querySelector(`label[for="${el.id}"]`)));
  }).map((el) => el.id || el.tagName));
  // The overlay (axes, scale bar, legend) is painted; the facts name the grid.
  results.e2e.overlay = await ux.evaluate(() => {
    const c = document.getElementById("overlay");
    const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
    let painted = 0;
    for (let i = 3; i < d.length; i += 4) painted += d[i] > 0 ? 1 : 0;
    const v = document.getElementById("view").getBoundingClientRect();
    const o = c.getBoundingClientRect();
    return { painted, same_box: [o.left, o.top, o.width, o.height].map(Math.round).join() === [v.left, v.top, v.width, v.height].map(Math.round).join(),
             facts: document.getElementById("factstable").textContent, edges: window.__pixelray.edgeLabels(),
             direction: window.__pixelray.direction() };
  });
  await ux.selectOption("#mode", "absorption");
  results.e2e.absorption_background = await ux.evaluate(() => getComputedStyle(document.getElementById("view")).backgroundColor);
  const icon = await fetch(new URL("favicon.ico", url).href);
  results.e2e.favicon = { status: icon.status, type: icon.headers.get("content-type") };
  // The readout names the view shown and its own angle from the camera.
  const said = await ux.evaluate(() => ({ text: document.getElementById("angle").textContent, dir: window.__pixelray.direction(),
                                          shown: window.__pixelray.shownView() }));
  const sv = man.views.find((v) => v.id === said.shown);
  const dotp = sv.direction.reduce((a, c, i) => a + c * said.dir[i], 0) / Math.hypot(...said.dir);
  results.e2e.readout = { ...said, angle: (Math.acos(Math.min(1, Math.max(-1, dotp))) * 180) / Math.PI };
  await ux.close();

  // The layout at four window sizes: the image's size on the screen, and anything wider than
  // the window (a screenshot of each for docs/web.md).
  results.e2e.layout = [];
  for (const [w, h] of [[1920, 1080], [1280, 800], [800, 600], [400, 800]]) {
    const lp = await browser.newPage();
    await lp.setViewportSize({ width: w, height: h });
    await lp.goto(new URL("#mode=emission_absorption&tf=ct_bone", url).href);
    await lp.waitForFunction(() => document.body.dataset.view !== undefined, null, { timeout: 60000 });
    const got = await lp.evaluate(() => {
      const r = document.getElementById("view").getBoundingClientRect();
      const wide = [...document.querySelectorAll("body *")].filter((el) => {
        const b = el.getBoundingClientRect();
        return b.width > 0 && b.right > innerWidth + 1;
      }).map((el) => el.id || el.tagName);
      return { canvas: [r.width, r.height], wide, scroll_width: document.documentElement.scrollWidth, tf_width: document.getElementById("tf").getBoundingClientRect().width };
    });
    await lp.screenshot({ path: join(out, `layout_${w}x${h}.png`) });
    results.e2e.layout.push({ size: [w, h], ...got });
    await lp.close();
  }

  // Dragging between samples with real pointer events (issue 27): with the frame-time goal at 0
  // every frame off the samples is drawn at the smallest scale and stretched; once the pointer
  // rests the same camera is drawn again at full resolution, in bands (the page answers input
  // between them). Each frame's input-to-frame latency is recorded.
  {
    const dg = await browser.newPage();
    await dg.setViewportSize({ width: 1280, height: 800 });
    await dg.goto(new URL(`#dataset=blobs&mode=emission_absorption&tf=ct_bone&dir=${startDir}`, url).href);
    await dg.waitForFunction(() => document.body.dataset.view !== undefined && window.__pixelray.ortho3Ready() && window.__pixelray.splinesShown(), null, { timeout: 60000 });
    await dg.waitForFunction(() => window.__pixelray.idle(), null, { timeout: 60000 });
    await dg.evaluate(() => window.__pixelray.setDragBudget(0));
    const box = await dg.evaluate(() => { const r = document.getElementById("view").getBoundingClientRect(); return [r.left + r.width / 2, r.top + r.height / 2]; });
    const frame = () => dg.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(() => r(0)))));
    await dg.mouse.move(box[0], box[1]);
    await dg.mouse.down();
    // The first move leaves the sample; what the renderers redo is counted over the rest.
    await dg.mouse.move(box[0] + 5, box[1] + 2);
    await frame();
    const workBefore = await dg.evaluate(() => window.__pixelray.rendererWork());
    let restRefined = 0;
    for (let i = 2; i <= 40; i++) {
      await dg.mouse.move(box[0] + 5 * i, box[1] + 2 * i);
      await frame();
      if (i === 20) {
        // The pointer rests mid-drag, button down: the camera is refined at full resolution (ortho3
        // steps at another length there, so emission–absorption wants another table), then moves on.
        const r0 = await dg.evaluate(() => window.__pixelray.refineState().refined);
        await dg.waitForFunction((b) => window.__pixelray.refineState().refined > b, r0, { timeout: 60000 });
        restRefined = (await dg.evaluate(() => window.__pixelray.refineState().refined)) - r0;
      }
    }
    const during = await dg.evaluate(() => window.__pixelray.refineState());
    const workDuring = await dg.evaluate(() => window.__pixelray.rendererWork());
    const before = await dg.evaluate(() => window.__pixelray.refineState().refined);
    await dg.mouse.up();
    await dg.waitForFunction((b) => window.__pixelray.refineState().refined > b && window.__pixelray.refineState().scale === 1 && window.__pixelray.idle(), before, { timeout: 60000 });
    await dg.waitForFunction((b) => window.__pixelray.refineState().scale === 1 && window.__pixelray.refineState().refined > b, before, { timeout: 60000 });
    const refinedPx = await dg.evaluate(() => window.__pixelray.readPixels());
    const method = await dg.evaluate(() => window.__pixelray.method());
    await dg.evaluate(() => window.__pixelray.setDragBudget(40));
    await dg.evaluate(() => window.__pixelray.timeFrame(1)); // the same camera, whole, at once
    const wholePx = await dg.evaluate(() => window.__pixelray.readPixels());
    let differ = 0;
    for (let k = 0; k < wholePx.length; k++) differ = Math.max(differ, Math.abs(wholePx[k] - refinedPx[k]));
    results.e2e.drag_latency = { frames: await dg.evaluate(() => window.__pixelray.dragLatency()), during, method, refined_vs_whole: differ, work: [workBefore, workDuring], rest_refined: restRefined,
                                 final: await dg.evaluate(() => window.__pixelray.refineState()) };
    await dg.close();
  }

  // A TF point dragged over a sample: with the frame-time goal at 0 each frame is drawn at the
  // smallest scale (emission–absorption from the draft pre-integration table), and once the
  // pointer rests the sample is drawn again whole, with the full table.
  {
    const tq = await browser.newPage();
    await tq.setViewportSize({ width: 1280, height: 800 });
    await tq.goto(new URL("#dataset=blobs&mode=emission_absorption&tf=ct_bone", url).href);
    await tq.waitForFunction(() => document.body.dataset.view !== undefined && window.__pixelray.splinesShown(), null, { timeout: 60000 });
    await tq.waitForFunction(() => window.__pixelray.idle(), null, { timeout: 60000 });
    await tq.evaluate(() => window.__pixelray.setDragBudget(0));
    await tq.evaluate(() => window.__pixelray.dragLatency(true));
    const frame = () => tq.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(() => r(0)))));
    const pts = (await tq.evaluate(() => window.__pixelray.tfEditor())).points;
    const k = pts.findIndex((p) => p[4] > 0.02 && p[0] > 0 && p[0] < 1);
    const [x, y] = await tq.evaluate((j) => window.__pixelray.tfPointClient(j), k);
    const before = await tq.evaluate(() => window.__pixelray.refineState().refined);
    await tq.mouse.move(x, y);
    await tq.mouse.down();
    for (let i = 1; i <= 8; i++) {
      await tq.mouse.move(x, y - 3 * i);
      await frame();
    }
    const during = await tq.evaluate(() => ({ ...window.__pixelray.refineState(), method: window.__pixelray.method() }));
    await tq.mouse.up();
    await tq.waitForFunction((b) => window.__pixelray.refineState().refined > b && window.__pixelray.refineState().scale === 1 && window.__pixelray.idle(), before, { timeout: 60000 });
    const refinedPx = await tq.evaluate(() => window.__pixelray.readPixels());
    await tq.evaluate(() => window.__pixelray.setDragBudget(40));
    await tq.evaluate(() => window.__pixelray.timeFrame(1));
    const wholePx = await tq.evaluate(() => window.__pixelray.readPixels());
    let differ = 0;
    for (let q = 0; q < wholePx.length; q++) differ = Math.max(differ, Math.abs(wholePx[q] - refinedPx[q]));
    // The UI canvases redrawn while dragging have CPU backing (ui/canvas2d.ts).
    const cpuCanvases = await tq.evaluate(() => Object.fromEntries(["tf", "overlay", "sphere"].map((id) => [id, document.getElementById(id).getContext("2d").getContextAttributes().willReadFrequently])));
    results.e2e.tf_drag = { frames: await tq.evaluate(() => window.__pixelray.dragLatency()), during, refined_vs_whole: differ, cpu_canvases: cpuCanvases,
                            moved: (await tq.evaluate(() => window.__pixelray.tfEditor())).points[k][4] - pts[k][4] };
    await tq.close();
  }

  // Zoom (issue 27): the wheel zooms about the cursor (the image point under it stays there),
  // the canvas is at the screen's device resolution, zoom and centre are in the URL and a reload
  // gives them back; past two screen pixels per ray the page says so.
  {
    const zp = await browser.newPage();
    await zp.setViewportSize({ width: 1280, height: 800 });
    await zp.goto(new URL(`#dataset=blobs&mode=mip&tf=ct_bone&dir=${startDir}`, url).href);
    await zp.waitForFunction(() => document.body.dataset.view !== undefined, null, { timeout: 60000 });
    const r = await zp.evaluate(() => { const b = document.getElementById("view").getBoundingClientRect(); return { x: b.left, y: b.top, w: b.width, backing: document.getElementById("view").width, dpr: devicePixelRatio }; });
    const cursor = [r.x + 0.3 * r.w, r.y + 0.4 * r.w];
    const under = () => zp.evaluate(([cx, cy]) => {
      const s = window.__pixelray.state;
      const b = document.getElementById("view").getBoundingClientRect();
      return [s.at[0] + ((cx - b.left) / b.width - 0.5) / s.zoom, s.at[1] + ((cy - b.top) / b.height - 0.5) / s.zoom];
    }, cursor);
    const before = await under();
    await zp.mouse.move(cursor[0], cursor[1]);
    for (let i = 0; i < 6; i++) await zp.mouse.wheel(0, -300);
    await zp.waitForFunction(() => window.__pixelray.state.zoom > 4, null, { timeout: 10000 });
    const after = await under();
    const hash = await zp.evaluate(() => location.hash);
    const note = await zp.evaluate(() => document.getElementById("zoomnote").textContent);
    const state = await zp.evaluate(() => ({ zoom: window.__pixelray.state.zoom, at: window.__pixelray.state.at }));
    await zp.screenshot({ path: join(out, "zoomed.png") });
    await zp.reload();
    await zp.waitForFunction(() => document.body.dataset.view !== undefined, null, { timeout: 60000 });
    const reloaded = await zp.evaluate(() => ({ zoom: window.__pixelray.state.zoom, at: window.__pixelray.state.at }));
    results.e2e.zoom = { canvas: r, before, after, hash, note, state, reloaded };
    await zp.close();
  }

  // The TF editor (issue 27): a point of zero opacity drags (it sits above the colour strip);
  // the strip shows the TF's colours; undo and redo; keyboard editing; numeric entry; invalid
  // values marked; reset to the preset.
  {
    const tp = await browser.newPage();
    await tp.setViewportSize({ width: 1280, height: 800 });
    await tp.goto(new URL("#dataset=blobs&mode=emission_absorption&tf=ct_bone", url).href);
    await tp.waitForFunction(() => document.body.dataset.view !== undefined, null, { timeout: 60000 });
    const ed = () => tp.evaluate(() => window.__pixelray.tfEditor());
    const start = await ed();
    const zero = start.points.findIndex((p) => p[4] === 0 && p[0] > 0 && p[0] < 1);
    const i = zero >= 0 ? zero : start.points.findIndex((p) => p[4] === 0);
    const [x, y] = await tp.evaluate((k) => window.__pixelray.tfPointClient(k), i);
    await tp.mouse.move(x, y);
    await tp.mouse.down();
    await tp.mouse.move(x + 6, y - 30, { steps: 5 });
    await tp.mouse.up();
    const dragged = await ed();
    const strip = await tp.evaluate(() => window.__pixelray.tfStrip(24));
    await tp.focus("#tf");
    await tp.keyboard.press("Control+z");
    const undone = await ed();
    await tp.keyboard.press("Control+Shift+z");
    const redone = await ed();
    // Keyboard: Tab to the first point, then up by 0.01 three times and by 0.1 once (Shift).
    await tp.evaluate(() => { document.getElementById("tf").blur(); });
    await tp.focus("#tf");
    await tp.evaluate(() => window.__pixelray.tfEditor()); // (no selection change)
    await tp.keyboard.press("Tab");
    const tabbed = await ed();
    for (let k = 0; k < 3; k++) await tp.keyboard.press("ArrowUp");
    await tp.keyboard.press("Shift+ArrowUp");
    const keyed = await ed();
    // Numeric entry of the selected point: an opacity of 1.5 is marked invalid and not used; 0.5 is.
    await tp.fill("#palpha", "1.5");
    await tp.press("#palpha", "Enter");
    const badAlpha = { invalid: await tp.getAttribute("#palpha", "aria-invalid"), points: (await ed()).points };
    await tp.fill("#palpha", "0.5");
    await tp.press("#palpha", "Enter");
    const goodAlpha = { invalid: await tp.getAttribute("#palpha", "aria-invalid"), points: (await ed()).points };
    await tp.fill("#density", "-1");
    await tp.press("#density", "Enter");
    const badDensity = { invalid: await tp.getAttribute("#density", "aria-invalid"), density: (await ed()).density };
    await tp.click("#tfreset");
    const reset = await ed();
    results.e2e.tf_editor = { start, zero: i, dragged, strip, undone, redone, tabbed, keyed, badAlpha, goodAlpha, badDensity, reset };
    await tp.screenshot({ path: join(out, "tf_editor.png") });
    await tp.close();
  }

  // Every mode's default image on two real stores (a 16-bit CT, a float simulation; the
  // fixture names them): its mean and spread as the screen shows it, and MinIP where the
  // default view's rays all cross air (a hint on the page), then at the view the fixture names.
  results.e2e.defaults = {};
  for (const [ds, insideView] of JSON.parse(arg("defaults", "[]"))) {
    const dp = await browser.newPage();
    await dp.goto(new URL(`#dataset=${ds}&mode=mip`, url).href);
    await dp.waitForFunction(() => document.body.dataset.view !== undefined || document.body.dataset.error !== undefined, null, { timeout: 60000 });
    const got = {};
    for (const mode of [...MM_MODES, ...LS_MODES]) {
      await dp.evaluate((m) => window.__pixelray.setMode(m), mode);
      if (LS_MODES.includes(mode)) await dp.waitForFunction(() => window.__pixelray.splinesShown(), null, { timeout: 60000 });
      await dp.waitForFunction(() => window.__pixelray.idle(), null, { timeout: 60000 });
      got[mode] = await dp.evaluate(() => window.__pixelray.shownStats());
      await dp.screenshot({ path: join(out, `default_${ds}_${mode}.png`) });
    }
    await dp.evaluate(() => window.__pixelray.setMode("minip"));
    await dp.evaluate((id) => window.__pixelray.goToView(id), insideView);
    await dp.waitForFunction((id) => window.__pixelray.shownView() === id && window.__pixelray.idle(), insideView, { timeout: 60000 });
    got.minip_inside = { view: insideView, ...(await dp.evaluate(() => window.__pixelray.shownStats())) };
    results.e2e.defaults[ds] = got;
    await dp.close();
  }
} catch (e) {
  if (!e.done) throw e;
} finally {
  await browser.close();
}
console.log(JSON.stringify(results));

async function onDemand() {
  const r = (results.ondemand = {});
  const page = await browser.newPage();
  const posts = [];
  const errors = [];
  page.on("request", (q) => q.method() === "POST" && posts.push(q.url()));
  page.on("pageerror", (e) => errors.push(String(e)));
  // Start on a stored sample (no request), then stop far from every sample.
  const man = await (await fetch(new URL("api/datasets/blobs", url))).json();
  await page.goto(new URL(`#mode=mip&tf=ct_bone&dir=${man.views[0].direction.join(",")}`, url).href);
  await page.waitForFunction(() => document.body.dataset.view !== undefined || document.body.dataset.error !== undefined, null, { timeout: 60000 });
  r.first_view = await page.evaluate(() => window.__pixelray.shownView());
  const t0 = Date.now();
  await page.evaluate(() => window.__pixelray.rotate(0.55, 0.3));
  await page.waitForFunction(() => window.__pixelray.shownView() >= 1000000 || document.body.dataset.error !== undefined, null, { timeout: 120000 });
  r.request_to_shown_ms = Date.now() - t0;
  r.error = await page.evaluate(() => document.body.dataset.error ?? null);
  r.shown = await page.evaluate(() => window.__pixelray.shownView());
  r.method = await page.evaluate(() => window.__pixelray.method());
  r.state = await page.evaluate(() => window.__pixelray.ondemand());
  r.hash = await page.evaluate(() => location.hash);
  r.posts = posts.length;
  writeFileSync(join(out, "ondemand.bin"), Buffer.from(await page.evaluate(() => window.__pixelray.readPixels())));
  await page.screenshot({ path: join(out, "ondemand.png") });
  // Zoomed past the store's resolution on that sample, at rest: a closer sample of the region in
  // view is asked for and drawn over the magnified sample.
  const tz = Date.now();
  await page.evaluate(() => window.__pixelray.setView2d(3.5, [0.45, 0.55]));
  await page.waitForFunction(() => window.__pixelray.region().shown || document.body.dataset.error !== undefined, null, { timeout: 120000 });
  r.zoom_to_region_ms = Date.now() - tz;
  r.region = await page.evaluate(() => window.__pixelray.region());
  r.region_posts = posts.length - r.posts;
  r.region_note = await page.evaluate(() => document.getElementById("zoomnote").textContent);
  r.region_hash = await page.evaluate(() => location.hash);
  writeFileSync(join(out, "ondemand_region.bin"), Buffer.from(await page.evaluate(() => window.__pixelray.regionPixels())));
  // Frames at rest with the region drawn upload neither its sample nor the view's again.
  const work0 = await page.evaluate(() => window.__pixelray.rendererWork());
  await page.evaluate(() => window.__pixelray.timeFrame(3));
  r.region_work = [work0, await page.evaluate(() => window.__pixelray.rendererWork())];
  r.region_still_shown = await page.evaluate(() => window.__pixelray.region().shown);
  await page.screenshot({ path: join(out, "ondemand_region.png") });
  // Off the sample (a small turn), the region's sample is not drawn.
  await page.evaluate(() => window.__pixelray.rotate(0.01, 0));
  r.region_after_turn = await page.evaluate(() => window.__pixelray.region().shown);
  r.page_errors = errors;
  await page.close();
  // Another client at the same place: the sample is in the manifest, nothing is computed.
  const other = await browser.newPage();
  const posts2 = [];
  other.on("request", (q) => q.method() === "POST" && posts2.push(q.url()));
  await other.goto(new URL(r.hash, url).href);
  await other.waitForFunction(() => document.body.dataset.view !== undefined || document.body.dataset.error !== undefined, null, { timeout: 60000 });
  await other.waitForTimeout(600);
  r.other_shown = await other.evaluate(() => window.__pixelray.shownView());
  r.other_posts = posts2.length;
  await other.close();
}
