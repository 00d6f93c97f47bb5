// Input-to-frame latency while dragging, in SwiftShader (`bench/run.py --only drag` builds the
// store and calls this): node bench/drag_bench.mjs --url URL --store NAME --out FILE.json
// Real pointer moves (Playwright's mouse) over the view: a short drag from a sample stays within
// the warp's reach (lsi for emission_absorption, mm_slabs for mip), a long one goes past it
// (ortho3_view); dragging a TF point redraws the sample itself (on-sample frames). For each drag
// the page records, per frame, the time from the oldest move not yet drawn to the frame drawn
// (main.ts `dragLatency`) and the resolution scale it drew at; the full-resolution frame of each
// method is timed too.
import { writeFileSync, mkdtempSync } from "node:fs";
import { join } from "node:path";
import { tmpdir } from "node:os";
import { createRequire } from "node:module";

const require = createRequire(new URL("../web/package.json", import.meta.url));
const { chromium } = require("playwright-core");
const arg = (k) => process.argv[process.argv.indexOf(`--${k}`) + 1];

const ctx = await chromium.launchPersistentContext(mkdtempSync(join(tmpdir(), "pixelray-drag-")), {
  executablePath: "/usr/bin/chromium",
  headless: true,
  viewport: { width: 1280, height: 800 },
  args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"],
});
const out = { drags: [] };
try {
  const page = await ctx.newPage();
  await page.goto(new URL(`#dataset=${arg("store")}&mode=emission_absorption&tf=ct_bone`, arg("url")).href);
  await page.waitForFunction(() => window.__pixelray && window.__pixelray.shownView() >= 0 && window.__pixelray.ortho3Ready(), null, { timeout: 300000 });
  const view = await page.evaluate(() => window.__pixelray.shownView());
  out.image_px = await page.evaluate(() => window.__pixelray.imagePx());
  const frame = () => page.evaluate(() => new Promise((r) => requestAnimationFrame(() => r(0))));
  const centre = await page.evaluate(() => { const r = document.getElementById("view").getBoundingClientRect(); return [r.left + r.width / 2, r.top + r.height / 2]; });
  const settle = async () => {
    await page.waitForFunction(() => window.__pixelray.idle() && window.__pixelray.refineState().scale === 1, null, { timeout: 300000 });
  };
  for (const mode of ["emission_absorption", "mip"]) {
    await page.evaluate((m) => window.__pixelray.setMode(m), mode);
    for (const [kind, lead, moves] of [["near", 0, 7], ["far", 14, 20]]) {
      for (let rep = 0; rep < 3; rep++) {
        await page.evaluate((id) => window.__pixelray.goToView(id), view);
        if (mode !== "mip") await page.waitForFunction(() => window.__pixelray.splinesShown(), null, { timeout: 300000 });
        await settle();
        await page.evaluate(() => window.__pixelray.dragLatency(true));
        await page.mouse.move(centre[0], centre[1]);
        await page.mouse.down();
        // A jump past the warp's reach first for the far drag (its first frame is not counted).
        if (lead) {
          await page.mouse.move(centre[0] + lead, centre[1]);
          await frame();
          await page.evaluate(() => window.__pixelray.dragLatency(true));
        }
        for (let i = 1; i <= moves; i++) {
          await page.mouse.move(centre[0] + lead + i, centre[1] + (i % 2));
          await frame();
        }
        await page.mouse.up();
        const frames = await page.evaluate(() => window.__pixelray.dragLatency(true));
        await settle();
        const full = await page.evaluate(() => ({ method: window.__pixelray.method(), ms: window.__pixelray.timeFrame(2) }));
        out.drags.push({ mode, kind, rep, frames, full });
      }
    }
  }
  // On-sample frames: drag the TF editor's third point up and down over the sample.
  await page.evaluate((m) => window.__pixelray.setMode(m), "emission_absorption");
  await page.evaluate((id) => window.__pixelray.goToView(id), view);
  await page.waitForFunction(() => window.__pixelray.splinesShown(), null, { timeout: 300000 });
  await settle();
  for (let rep = 0; rep < 3; rep++) {
    const [x, y] = await page.evaluate(() => window.__pixelray.tfPointClient(2));
    await page.evaluate(() => window.__pixelray.dragLatency(true));
    await page.mouse.move(x, y);
    await page.mouse.down();
    for (let i = 1; i <= 20; i++) {
      await page.mouse.move(x, y - (i % 10) * 2);
      await frame();
    }
    await page.mouse.up();
    const frames = await page.evaluate(() => window.__pixelray.dragLatency(true));
    out.drags.push({ mode: "emission_absorption", kind: "tf", rep, frames, full: { method: "sample", ms: await page.evaluate(() => window.__pixelray.timeFrame(2)) } });
  }
  await page.close();
} finally {
  await ctx.close();
}
writeFileSync(arg("out"), JSON.stringify(out));
