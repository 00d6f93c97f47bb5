// The notebook's viewer in JupyterLab, in headless Chromium (Debian's /usr/bin/chromium through
// playwright-core). Run by python/tests/test_notebook.py, which starts JupyterLab (with
// expose_app_in_browser, so that `window.jupyterapp` runs its commands) on a copy of
// examples/pixelray.ipynb:
//   node test/notebook_test.mjs --url http://127.0.0.1:PORT/ --token T --notebook examples/pixelray.ipynb --out DIR
// 1. open the notebook and run every cell: the widget's iframe shows the client, whose data came
//    through the kernel, in the mode the notebook set after showing it;
// 2. rotate in the client: the kernel's traits read back the new direction and state;
// 3. set `viewer.mode`, `zoom` and `center` in the kernel: the client follows, in place.
// The last line of stdout is a JSON object of what was seen, for the Python test to assert.
import { mkdtempSync } from "node:fs";
import { join } from "node:path";
import { tmpdir } from "node:os";
import { chromium } from "playwright-core";

const arg = (k, d) => {
  const i = process.argv.indexOf(`--${k}`);
  return i > 0 ? process.argv[i + 1] : d;
};
const url = arg("url");
const token = arg("token");
const notebook = arg("notebook");
const out = arg("out");
const result = {};

const browser = await chromium.launchPersistentContext(mkdtempSync(join(tmpdir(), "pixelray-lab-")), {
  executablePath: "/usr/bin/chromium",
  headless: true,
  viewport: { width: 1280, height: 1000 },
  args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"],
});
try {
  const page = await browser.newPage();
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  // The viewer asks the kernel, not any server: no request of the page reaches pixelray's API or a store.
  const direct = [];
  page.on("request", (r) => {
    if (/\/(stores|api\/datasets|api\/presets)(\/|$)/.test(new URL(r.url()).pathname)) direct.push(r.url());
  });
  await page.goto(new URL(`lab/tree/${notebook}?token=${token}`, url).href);
  // The notebook open, its kernel started.
  await page.waitForFunction(() => {
    const w = window.jupyterapp?.shell?.currentWidget;
    return w?.sessionContext?.session?.kernel?.connectionStatus === "connected" && w.sessionContext.session.kernel.status === "idle";
  }, null, { timeout: 120000 });
  await page.evaluate(() => window.jupyterapp.commands.execute("notebook:run-all-cells"));
  // Every cell run: the last one's PNG is out.
  await page.waitForFunction(() => {
    const nb = window.jupyterapp.shell.currentWidget;
    const cells = nb.content.widgets;
    const last = cells[cells.length - 1].model;
    return nb.sessionContext.session.kernel.status === "idle" && last.outputs.length > 0
      && JSON.stringify(last.outputs.get(0).toJSON()).includes("image/png");
  }, null, { timeout: 180000 });
  result.outputs = await page.evaluate(() => window.jupyterapp.shell.currentWidget.content.widgets
    .filter((c) => c.model.type === "code").map((c) => Array.from({ length: c.model.outputs.length }, (_, i) => Object.keys(c.model.outputs.get(i).toJSON().data ?? {}))));

  // 1. The client in the widget's iframe, idle on its first view.
  const handle = await page.waitForSelector('iframe[title="pixelray viewer"]', { timeout: 60000 });
  const frame = await handle.contentFrame();
  const settled = (mode) => frame.waitForFunction((md) => {
    const p = window.__pixelray;
    return p && p.state.mode === md && p.idle() && p.shownView() >= 0;
  }, mode, { timeout: 120000 });
  await settled("emission_absorption");
  await handle.scrollIntoViewIfNeeded();
  result.first = await frame.evaluate(() => ({ stats: window.__pixelray.shownStats(), state: window.__pixelray.state,
    error: document.body.dataset.error ?? "" }));
  await page.screenshot({ path: join(out, "lab.png") });
  await handle.screenshot({ path: join(out, "widget.png") });

  // The kernel's traits, read from the page (JupyterLab's own kernel connection).
  const kernelSays = () => page.evaluate(async () => {
    const k = window.jupyterapp.shell.currentWidget.sessionContext.session.kernel;
    const f = k.requestExecute({ code: "import json; print(json.dumps({'mode': viewer.mode, 'direction': viewer.direction, 'tf': viewer.tf, 'state': viewer.state}))" });
    let text = "";
    f.onIOPub = (m) => {
      if (m.header.msg_type === "stream") text += m.content.text;
    };
    await f.done;
    return JSON.parse(text.trim().split("\n").pop());
  });
  const run = (code) => page.evaluate(async (c) => {
    const k = window.jupyterapp.shell.currentWidget.sessionContext.session.kernel;
    const f = k.requestExecute({ code: c });
    let err = "";
    f.onIOPub = (m) => {
      if (m.header.msg_type === "error") err = m.content.ename + ": " + m.content.evalue;
    };
    await f.done;
    return err;
  }, code);
  result.kernelFirst = await kernelSays();

  // 2. A rotation in the client reaches the kernel's traits.
  await frame.evaluate(() => window.__pixelray.rotate(0.35, 0.1));
  await frame.waitForFunction(() => window.__pixelray.idle(), null, { timeout: 60000 });
  result.rotated = await frame.evaluate(() => ({ state: window.__pixelray.state }));
  // The traits follow as the page posts its state (the comm's round trip).
  for (let i = 0; i < 50; i++) {
    result.kernelRotated = await kernelSays();
    const d = result.kernelRotated.direction;
    const want = result.rotated.state.dir;
    if (Math.hypot(d[0] - want[0], d[1] - want[1], d[2] - want[2]) < 1e-3) break;
    await page.waitForTimeout(100);
  }

  // 3. Traits set in the kernel: the client shows that mode and zoom in place (no new page), at the
  // same direction.
  await frame.evaluate(() => (window.__samePage = true));
  result.setError = await run("with viewer.hold_sync():\n    viewer.mode = 'mip'\n    viewer.zoom = 2.0\n    viewer.center = [0.4, 0.55]");
  await settled("mip");
  result.afterSet = await frame.evaluate(() => ({ stats: window.__pixelray.shownStats(), state: window.__pixelray.state,
    error: document.body.dataset.error ?? "", samePage: window.__samePage === true }));
  // The kernel reads back what it set, once the page posted the state it ended in.
  for (let i = 0; i < 50; i++) {
    result.kernelAfterSet = await kernelSays();
    if (result.kernelAfterSet.mode === "mip" && result.kernelAfterSet.state.includes("zoom=2")) break;
    await page.waitForTimeout(100);
  }
  await handle.screenshot({ path: join(out, "widget_mip.png") });
  result.pageErrors = errors;
  result.directRequests = direct;
} finally {
  await browser.close();
}
console.log(JSON.stringify(result));
