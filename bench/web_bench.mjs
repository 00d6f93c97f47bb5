// Browser figures for `make bench` (bench/run.py --only web starts the servers and calls this):
//   node bench/web_bench.mjs --url URL --throttled-url URL --out FILE.json
// time to first image and bytes fetched (loopback, and through the server's simulated link), the frame
// time of every mode in SwiftShader, GPU bytes per view for each texture layout, and a new view's decode in
// the worker for each store of --decode-stores, and each mode's first images on the simulated link for each
// store of --wire-stores.
import { readFileSync, writeFileSync } from "node:fs";
import { createRequire } from "node:module";

const require = createRequire(new URL("../web/package.json", import.meta.url));
const { chromium } = require("playwright-core");
const arg = (k) => process.argv[process.argv.indexOf(`--${k}`) + 1];
// The core's modes (web/src/registry.json, from pixelray._core.registry()).
const REGISTRY = JSON.parse(readFileSync(new URL("../web/src/registry.json", import.meta.url), "utf8"));
const MODES = REGISTRY.modes.map((m) => m.name);
const MM_MODES = REGISTRY.modes.filter((m) => m.reads === "mm").map((m) => m.name);

const browser = await chromium.launch({
  executablePath: "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"],
});
const ctx = await browser.newContext();
/** A page load as a first visit: a context of its own, so nothing is cached, not even what the
 * page's workers fetched (disabling the page's cache leaves theirs). */
const firstVisit = async (url, wait, read) => {
  const c = await browser.newContext();
  try {
    const p = await c.newPage();
    await p.goto(url);
    await p.waitForFunction(wait, null, { timeout: 300000 });
    return await p.evaluate(read);
  } finally {
    await c.close();
  }
};
const out = {};
/** The median of `xs` (numbers). */
const median = (xs) => {
  const s = [...xs].sort((a, b) => a - b);
  return s.length % 2 ? s[(s.length - 1) / 2] : (s[s.length / 2 - 1] + s[s.length / 2]) / 2;
};
/** First visits per figure: the first image's times vary by hundreds of ms from one visit to the next on a software GPU. */
const VISITS = 5;
const WIRE_VISITS = 3;
try {
  // The first image of MIP (the MM-PRI alone) and of emission_absorption (the MM- and LS-PRI).
  for (const [key, url, mode] of [["loopback", arg("url"), "mip"], ["throttled", arg("throttled-url"), "mip"],
                                  ["loopback_ea", arg("url"), "emission_absorption"], ["throttled_ea", arg("throttled-url"), "emission_absorption"]]) {
    const runs = [];
    for (let i = 0; i < VISITS; i++) {
      // The first image may be a spline mode's MIP from the MM-PRI sent ahead; then the mode's own, in a
      // spline mode from the splines' base layer (store format 4); then the one from the whole data.
      runs.push(await firstVisit(new URL(`#mode=${mode}&tf=ct_bone&dir=0.3,-0.9,0.3`, url).href,
        () => window.__pixelray && window.__pixelray.fullModeImageMs() >= 0,
        () => ({ first_image_ms: window.__pixelray.firstImageMs(), first_mode_image_ms: window.__pixelray.firstModeImageMs(),
                 data_bytes_at_first_image: window.__pixelray.firstImageBytes(), data_bytes_at_mode_image: window.__pixelray.firstModeImageBytes(),
                 full_mode_image_ms: window.__pixelray.fullModeImageMs(), data_bytes_at_full_mode_image: window.__pixelray.fullModeImageBytes(),
                 resources: performance.getEntriesByType("resource").map((e) => e.name), marks: window.__pixelray.stats.marks })));
    }
    out[key] = runs;
  }
  // Frame time per mode (loopback).
  const page = await ctx.newPage();
  await page.goto(new URL("#mode=mip&tf=ct_bone&dir=0.3,-0.9,0.3", arg("url")).href);
  await page.waitForFunction(() => window.__pixelray && window.__pixelray.shownView() >= 0, null, { timeout: 120000 });
  out.image_px = await page.evaluate(() => window.__pixelray.imagePx());
  out.view = await page.evaluate(() => window.__pixelray.shownView());
  // On the sample itself (the URL's direction is between samples).
  await page.evaluate((id) => window.__pixelray.goToView(id), out.view);
  out.frames = {};
  for (const mode of MODES) {
    await page.evaluate((m) => window.__pixelray.setMode(m), mode);
    if (!MM_MODES.includes(mode)) await page.waitForFunction(() => window.__pixelray.splinesShown(), null, { timeout: 120000 });
    out.frames[mode] = await page.evaluate(() => window.__pixelray.timeFrame(3));
  }
  out.view_bytes = await page.evaluate(() => window.__pixelray.viewBytes());
  out.hash = await page.evaluate(() => location.hash);
  // Views between the samples: recomputing one sample's slab images, and frames of a camera 1.8°
  // off the sample (warped) against frames on it.
  out.between = {};
  for (const mode of ["emission_absorption", "mop"]) {
    await page.evaluate((id) => window.__pixelray.goToView(id), out.view);
    await page.evaluate((m) => window.__pixelray.setMode(m), mode);
    if (mode === "emission_absorption") {
      await page.waitForFunction(() => window.__pixelray.splinesShown(), null, { timeout: 120000 });
      out.between.lsi_recompute_ms = await page.evaluate(() => window.__pixelray.timeLsi(3));
    }
    const onSample = await page.evaluate(() => window.__pixelray.timeFrame(3));
    await page.evaluate(() => window.__pixelray.dragBy(0.03, 0.01));
    // The slab images are made between frames, a band at a time: the frames after that warp them.
    await page.waitForFunction(() => window.__pixelray.slabsIdle(), null, { timeout: 600000 });
    const method = await page.evaluate(() => window.__pixelray.method());
    out.between[mode] = { on_sample_ms: onSample, method, between_ms: await page.evaluate(() => window.__pixelray.timeFrame(3)) };
  }
  await page.close();
  // The wire: per store of --wire-stores and per mode, fresh page loads through the simulated link:
  // the first image, the mode's own first image and its image from the view's whole data.
  out.wire = [];
  for (const store of (arg("wire-stores") ?? "").split(",").filter(Boolean)) {
    for (const mode of MODES) {
      const runs = [];
      for (let i = 0; i < WIRE_VISITS; i++) {
        runs.push(await firstVisit(new URL(`#dataset=${store}&mode=${mode}&tf=ct_bone&dir=0.3,-0.9,0.3`, arg("throttled-url")).href,
          () => window.__pixelray && window.__pixelray.fullModeImageMs() >= 0,
          () => ({ first_ms: window.__pixelray.firstImageMs(), mode_ms: window.__pixelray.firstModeImageMs(),
                   mode_bytes: window.__pixelray.firstModeImageBytes(), full_ms: window.__pixelray.fullModeImageMs(),
                   full_bytes: window.__pixelray.fullModeImageBytes(), image_px: window.__pixelray.imagePx() })));
      }
      // Each time the median of the visits; the bytes (the same in each) from the first.
      out.wire.push({ store, mode, ...runs[0], first_ms: median(runs.map((r) => r.first_ms)), mode_ms: median(runs.map((r) => r.mode_ms)),
                      full_ms: median(runs.map((r) => r.full_ms)), runs });
    }
  }
  // A new view's decode in the worker, per store: request → decoded view, best of 3 after a warm-up.
  out.decode = [];
  for (const store of (arg("decode-stores") ?? "").split(",").filter(Boolean)) {
    const p = await ctx.newPage();
    await p.goto(new URL(`#dataset=${store}&mode=mip&tf=ct_bone`, arg("url")).href);
    await p.waitForFunction(() => window.__pixelray && window.__pixelray.shownView() >= 0, null, { timeout: 120000 });
    for (const view of [0, 4, 8]) {
      const runs = (await p.evaluate((id) => window.__pixelray.timeDecode(id, 4), view)).slice(1);
      const best = runs.reduce((a, r) => (r.reply_ms < a.reply_ms ? r : a));
      out.decode.push({ store, view, ...best, runs: runs.map((r) => r.reply_ms) });
    }
    await p.close();
  }
} finally {
  await browser.close();
}
writeFileSync(arg("out"), JSON.stringify(out));
console.log(JSON.stringify(out));
