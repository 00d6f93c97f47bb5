// The volume browser: dataset picker, MM modes on the GPU, TF editor, trackball, view-sphere
// map, stats, URL state. A TF edit re-renders from the MM-PRI already on the GPU (no request).
import { datasets, manifest, presets as fetchPresets, requestView, viewJob, ONDEMAND_BASE, diameterOf, storedView, type Dataset, type Manifest, type ViewEntry, type ViewJob } from "./api/store";
import { ViewCache } from "./cache/cache";
import { createContext, upload, type Tex } from "./gl/context";
import { clientTableSize, MM_MODES, MmRenderer, type MmMode } from "./renderers/mm";
import { SplineRenderer, SPLINE_MODES, type SplineMode } from "./renderers/splines";
import { antipodeMm, antipodeSplines, tiledStack, type Splines } from "./api/splines";
import { decodeState, encodeState, type UrlState } from "./state/url";
import { camera, LsiRenderer, ON_SAMPLE_DEG, WARP, type Camera, type SlabJob, type SlabSet } from "./renderers/lsi";
import { Ortho3Renderer } from "./renderers/ortho3";
import { ImageTarget, warmPresent } from "./gl/present";
import { parseTf, tfTable, type TfPoint, type TransferFunction } from "./tf/model";

const MODES: string[] = [...MM_MODES, ...SPLINE_MODES];
const isSpline = (m: string) => (SPLINE_MODES as readonly string[]).includes(m);
import { blendWeights, defaultUp, dot, drag, nearest, nearestSamples, type V3 } from "./ui/sphere";

/** Neighbouring view samples prefetched around the one shown. */
const PREFETCH = 6;
/** On-demand samples: asked for this long after the user stops, when no stored sample is within
 * the warp threshold (WARP.maxDeg); the job's state is polled this often. */
const ONDEMAND = { debounceMs: 300, pollMs: 150 };
import { TfEditor } from "./ui/tf_editor";
import { autoThreshold, autoWindow, isGrey, MODE_INFO, windowTf } from "./ui/window";
import { drawOverlay, edgeLabels, formatLength, patientLetters, screenAxes, spacingUnit, type Legend } from "./ui/overlay";
import { evalTf } from "./tf/model";
import { DEPTH_PRESETS, type DepthFunction } from "./tf/depth";

/** The depth function of the URL state: a preset, or its kind with edited parameters. */
function depthOf(s: UrlState): DepthFunction {
  const p = s.dparams;
  if (s.depth === "exponential") return p ? { kind: "exponential", density: p[0] } : DEPTH_PRESETS.exponential;
  return p ? { kind: "ramp", near: p[0], far: p[1] } : DEPTH_PRESETS.ramp;
}
import type { CancelRequest, FetchReply, FetchRequest } from "./worker/fetch.worker";
import { spawnFetchWorker } from "./worker/spawn";
import { initialHash, onStateFromHost, reloadWith, saveHash, wireWorker } from "./host";
import { uiContext2d } from "./ui/canvas2d";

const $ = <T extends HTMLElement>(id: string) => document.getElementById(id) as T;
const view = $<HTMLCanvasElement>("view");

/** Show `e` in the error banner (role=alert, dismissible). A `transient` error (the server did
 * not answer) is cleared by the next view that arrives; others stay until dismissed. */
function showError(e: unknown, transient = false) {
  const el = $("error");
  $("errortext").textContent = e instanceof Error ? e.message : String(e);
  el.style.display = "block";
  el.dataset.transient = transient ? "1" : "";
  document.body.dataset.error = $("errortext").textContent ?? "";
}

function clearError(onlyTransient: boolean) {
  const el = $("error");
  if (onlyTransient && el.dataset.transient !== "1") return;
  el.style.display = "none";
  delete document.body.dataset.error;
}

/** Whether a failed fetch may succeed when tried again: the server or the link failed, not the
 * store's data (a damaged or corrupt store stays so). */
function isTransient(msg: string): boolean {
  return !/damaged|checksum|corrupt|does not decode|not written by the build/i.test(msg);
}

/** The background a mode's image is composited over: white for absorption (a dark absorber
 * over a white light, I₀ = 1, as the CLI draws it), black otherwise. */
function backgroundOf(mode: string): string {
  return mode === "absorption" ? "#fff" : "#000";
}

interface Stats {
  bytes: number;
  requests: number;
  frameMs: number;
  /** Milestones of the first image, ms since navigation start. */
  marks: Record<string, number>;
}

async function start() {
  const stats: Stats = { bytes: 0, requests: 0, frameMs: 0, marks: { script: performance.now() } };
  const state: UrlState = decodeState(initialHash());
  // First what waits on the link: the API's answers (the manifest of the dataset the address
  // names beside the list of datasets; a page from `pixelray serve` holds the list and the first
  // dataset's manifest already) and the worker with its decoders, whose scripts load meanwhile. The GL context comes once the first view is asked for: making it (and its first
  // programs) holds this thread for a long while on a software GPU, and the page's fetches and
  // their answers wait for the thread.
  const presetsP = fetchPresets();
  const asked = state.dataset;
  const named = asked ? manifest(asked) : undefined;
  named?.catch(() => {}); // not a dataset of this server: the list says so below
  const allP = datasets();
  allP.catch(() => {}); // awaited below
  presetsP.catch(() => {}); // awaited below
  const worker = wireWorker(spawnFetchWorker());
  /** Each request to the worker (view −1: the orthogonal LS-PRIs) and when it was posted (tests). */
  const requestLog: { view: number; splines: boolean; at: number }[] = [];
  const post = (req: FetchRequest) => {
    requestLog.push({ view: req.viewId, splines: req.splines, at: performance.now() });
    worker.postMessage(req);
  };
  const all: Dataset[] = await allP;
  if (all.length === 0) throw new Error("The server holds no datasets.");
  const ds = all.find((d) => d.name === state.dataset) ?? all[0];
  if (state.dataset && ds.name !== state.dataset)
    showError(`This server has no dataset named "${state.dataset}"; it holds ${all.map((d) => d.name).join(", ")}. Showing ${ds.name}.`);
  state.dataset = ds.name;
  stats.marks.datasets = performance.now();
  const [m, presetJson]: [Manifest, Record<string, unknown>] = await Promise.all([named && ds.name === asked ? named : manifest(ds.name), presetsP]);
  stats.marks.manifest = performance.now();
  // Views by id: the store's geodesic samples, then its on-demand ones (level −1).
  type View = { id: number; direction: V3; level: number; up: V3 };
  const views = new Map<number, View>();
  const addView = (v: ViewEntry): View => {
    const e: View = { id: v.id, direction: v.direction as V3, level: v.level, up: v.up as V3 };
    views.set(v.id, e);
    return e;
  };
  for (const v of m.views) addView(v);
  // Only finished views can be fetched (a store still building has the first ones, coarse to fine).
  const avail: View[] = m.views.slice(0, ds.views).map((v) => views.get(v.id)!);
  // Closer samples of regions (a `window`) are not views of the whole volume: only the zoom reads them.
  for (const v of m.ondemand?.views ?? []) if (!v.window) avail.push(addView(v));
  if (avail.length === 0) throw new Error(`Dataset ${ds.name} has no finished view samples yet.`);
  const levels = 1 << m.quantisation.scalar_bits;
  const diameter = diameterOf(m);
  /** A cached view; `coarse`: its splines are the base layer alone (store format 4), the whole come later. */
  const cache = new ViewCache<{ mm: Float32Array; n: number; splines?: Splines; coarse?: boolean }>({ cpuBudgetBytes: 256 << 20, maxInFlight: 2 }, views);
  let seq = 0;
  /** Ask the worker for view `id` in the page's mode; returns the request's seq. */
  const request = (id: number): number => {
    stats.marks.first_request ??= performance.now();
    stats.requests++;
    post(Object.freeze({ seq: ++seq, storeUrl: ds.url, manifest: m, viewId: id, splines: isSpline(state.mode) }) satisfies FetchRequest);
    return seq;
  };
  // The first view is asked for now: the worker fetches it while the page builds its controls.
  cache.visible = nearest(state.dir, avail).id;
  cache.want(cache.visible);
  for (const id of cache.next(state.dir)) request(id);
  const gl = createContext(view);
  const renderer = new MmRenderer(gl);
  const ea = new SplineRenderer(gl, state.layout);
  let eaTfDirty = true;
  let splinesOf = -1;
  // The first frames' programs compile in the GPU process while the view is fetched: the mode's
  // (a spline mode first shows the view's MIP, then its own), and the one that presents each frame.
  renderer.warm(isSpline(state.mode) || !MODES.includes(state.mode) ? "mip" : state.mode as MmMode);
  warmPresent(gl);
  if (isSpline(state.mode)) ea.warm(state.mode as SplineMode);
  gl.flush();
  stats.marks.context = performance.now();
  const presets = new Map(Object.entries(presetJson).map(([k, v]) => [k, parseTf(v, `preset ${k}`)]));

  // Controls.
  const dsSel = $<HTMLSelectElement>("dataset");
  for (const d of all) dsSel.add(new Option(`${d.name} (${d.views} views, ${d.image_px} px)`, d.name, false, d.name === ds.name));
  dsSel.onchange = () => {
    state.dataset = dsSel.value;
    reloadWith(encodeState(state));
  };
  const modeSel = $<HTMLSelectElement>("mode");
  for (const md of MODES) {
    const o = new Option(MODE_INFO[md]?.label ?? md, md, false, md === state.mode);
    o.title = MODE_INFO[md]?.about ?? "";
    modeSel.add(o);
  }
  if (!MODES.includes(state.mode)) state.mode = "mip";
  modeSel.value = state.mode;
  const presetSel = $<HTMLSelectElement>("preset");
  for (const k of presets.keys()) presetSel.add(new Option(k, k));
  presetSel.add(new Option("custom", "custom"));
  const tieSel = $<HTMLSelectElement>("tie");
  tieSel.value = state.tie;
  const density = $<HTMLInputElement>("density");
  const depthSel = $<HTMLSelectElement>("depth");
  depthSel.value = state.depth;
  const thr = $<HTMLInputElement>("thr");
  thr.value = String(state.thr);
  const intensitySel = $<HTMLSelectElement>("intensity");
  intensitySel.value = state.intensity;
  const wlo = $<HTMLInputElement>("wlo");
  const whi = $<HTMLInputElement>("whi");
  const [vlo, vhi] = m.volume.value_range as [number, number];
  const toData = (s: number) => vlo + s * (vhi - vlo);
  const fromData = (v: number) => (vhi > vlo ? (v - vlo) / (vhi - vlo) : 0);
  const r4 = (v: number) => Math.round(v * 1e4) / 1e4;
  const showWindow = () => {
    if (!state.win) return;
    if (document.activeElement !== wlo) wlo.value = String(Number(toData(state.win[0]).toPrecision(5)));
    if (document.activeElement !== whi) whi.value = String(Number(toData(state.win[1]).toPrecision(5)));
    for (const el of [wlo, whi]) el.removeAttribute("aria-invalid");
  };
  /** Marks `el` invalid (or not), with the reason as its title; the value is used only if valid. */
  const valid = (el: HTMLInputElement, ok: boolean, why: string) => {
    el.setAttribute("aria-invalid", String(!ok));
    el.title = ok ? "" : why;
    return ok;
  };
  const dp0 = $<HTMLInputElement>("dp0");
  const dp1 = $<HTMLInputElement>("dp1");
  const showDepth = () => {
    const d = depthOf(state);
    dp0.value = String(d.kind === "ramp" ? d.near : d.kind === "exponential" ? d.density : 0);
    dp1.value = d.kind === "ramp" ? String(d.far) : "";
    dp1.style.display = d.kind === "ramp" ? "" : "none";
  };
  showDepth();
  const depthEdited = () => {
    const a = Number(dp0.value);
    const b = Number(dp1.value);
    const ok = (v: number) => Number.isFinite(v) && v >= 0;
    if (state.depth === "ramp" && ok(a) && ok(b)) state.dparams = [a, b];
    else if (state.depth === "exponential" && ok(a)) state.dparams = [a];
    else return;
    saveHash(encodeState(state));
    draw();
  };
  dp0.onchange = depthEdited;
  dp1.onchange = depthEdited;
  const layoutSel = $<HTMLSelectElement>("layout");
  layoutSel.value = state.layout;

  const base = presets.get(state.tf) ?? presets.get("ct_bone") ?? [...presets.values()][0];
  let tf: TransferFunction = { ...base, points: (state.points as TfPoint[] | undefined) ?? base.points, tie: state.tie, density_scale: state.density ?? base.density_scale };
  presetSel.value = state.points ? "custom" : presets.has(state.tf) ? state.tf : base.name;
  density.value = String(tf.density_scale);
    density.removeAttribute("aria-invalid");
  // The panel's TF plot is drawn after the first image (or after 2 s without one): drawing it
  // before would hold the thread the first view is drawn on.
  let firstImageSeen = () => {};
  const firstImage = new Promise<void>((r) => (firstImageSeen = r));
  setTimeout(firstImageSeen, 2000);
  const editor = new TfEditor($<HTMLCanvasElement>("tf"), tf.points, m.volume.histogram, [vlo, vhi],
    { value: $<HTMLInputElement>("pval"), alpha: $<HTMLInputElement>("palpha"), colour: $<HTMLInputElement>("pcolour"), remove: $<HTMLButtonElement>("pdel") },
    firstImage);
  /** Where the grey modes take their intensity from a window: the window's grey ramp, else the TF. */
  const effTf = (): TransferFunction =>
    isGrey(state.mode) && state.intensity === "window" && state.win ? windowTf({ lo: state.win[0], hi: state.win[1] }) : tf;
  let eff: TransferFunction = tf;
  let appliedTf = "";
  /** The TF the renderers hold, made current (new tables only when it changed). */
  const applyTf = () => {
    const e = effTf();
    const key = JSON.stringify([e.points, e.density_scale, e.tie, e.table_size]);
    if (key === appliedTf) return;
    appliedTf = key;
    eff = e;
    renderer.setTf(e);
    eaTfDirty = true;
    tfGen++;
  };

  /** Failed fetches of each view so far (the backoff of its next try). */
  const retries = new Map<number, number>();
  let shown = -1;
  let wanted = -1;
  let dir: V3 = state.dir;
  const imgPx = m.build.image_px;
  // The image fills the space the panel leaves (square pixels), whatever the window's size.
  // Zoom and pan of the image on the screen (the wheel about the cursor, shift-drag), in the URL.
  const ZOOM = { min: 0.5, max: 32 };
  let zoom = state.zoom;
  /** The image point (uv, row 0 at the top) at the canvas's centre. */
  let at: [number, number] = [...state.at];
  const overlay = $<HTMLCanvasElement>("overlay");
  const fit = () => {
    const r = $("main").getBoundingClientRect();
    const css = Math.max(64, Math.floor(Math.min(r.width, r.height) * 0.96));
    view.style.width = view.style.height = `${css}px`;
    const dpr = window.devicePixelRatio || 1;
    // The canvas at the screen's device resolution; the image is presented on it (zoomed).
    if (view.width !== Math.round(css * dpr)) {
      view.width = view.height = Math.round(css * dpr);
      if (shown >= 0) present();
    }
    overlay.style.width = overlay.style.height = `${css}px`;
    overlay.width = overlay.height = Math.round(css * dpr);
    // (It annotates the image: painted with the first one.)
    if (shown >= 0) paintOverlay();
  };
  // The overlay: orientation axes, scale bar, colour legend (ui/overlay.ts).
  const unit = spacingUnit(m.volume.source, Boolean(m.volume.orientation));
  const legendOf = (): Legend | null => {
    const k = 48;
    const fmt = (v: number) => String(Number(v.toPrecision(4)));
    const md = state.mode;
    if (isGrey(md) && state.intensity === "window" && state.win) {
      return { colours: Array.from({ length: k }, (_, i) => [i / (k - 1), i / (k - 1), i / (k - 1)] as [number, number, number]),
               lo: fmt(toData(state.win[0])), hi: fmt(toData(state.win[1])), title: "window" };
    }
    const at = (i: number) => evalTf(tf.points, i / (k - 1));
    const colours = Array.from({ length: k }, (_, i) => {
      const v = at(i);
      if (isGrey(md)) return [v[3], v[3], v[3]] as [number, number, number];
      if (md === "absorption") return [1 - v[3], 1 - v[3], 1 - v[3]] as [number, number, number];
      return [v[0], v[1], v[2]] as [number, number, number];
    });
    return { colours, lo: fmt(vlo), hi: fmt(vhi), title: isGrey(md) ? "TF opacity" : md === "absorption" ? "absorption (TF opacity)" : "TF colour" };
  };
  let overlayOn = true;
  /** The camera direction the overlay was last painted for. */
  let overlayDir = "";
  const paintOverlay = () => {
    overlayDir = dir.join();
    if (!overlayOn) {
      uiContext2d(overlay).clearRect(0, 0, overlay.width, overlay.height);
      return;
    }
    const cam = camera(dir, defaultUp(dir));
    const cssW = overlay.width / (window.devicePixelRatio || 1);
    drawOverlay(overlay, window.devicePixelRatio || 1, {
      axes: screenAxes(cam.direction, cam.right, cam.up),
      worldPerPx: diameter / (cssW * zoom),
      unit,
      legend: legendOf(),
      edges: m.volume.orientation ? edgeLabels(cam.right, cam.up, m.volume.orientation.axes) : null,
    }, state.mode === "absorption");
  };
  // Dataset facts.
  {
    const v = m.volume;
    const b = m.build as Record<string, unknown>;
    const sum = (m as unknown as { summary?: Record<string, number> }).summary ?? {};
    const mb = (x: number) => (x >= 1 << 20 ? `${(x / 1048576).toFixed(1)} MB` : `${(x / 1024).toFixed(0)} kB`);
    const rows: [string, string][] = [
      ["source", v.source],
      ["grid", `${v.dims.join(" × ")} points, spacing ${v.spacing.map((x) => Number(x.toPrecision(4))).join(" × ")}${unit ? " " + unit : ""}`],
      ["size", `${v.dims.map((d, i) => formatLength((d - 1) * v.spacing[i], unit)).join(" × ")}`],
      ["type", v.dtype],
      ["values", `${Number(vlo.toPrecision(6))} to ${Number(vhi.toPrecision(6))}`],
      ["views", `${ds.views} of ${m.views.length} at level ${String(b.level)}, ${String(b.image_px)} px`],
      ["ε", `${String(b.epsilon)}${b.quality_db ? ` (for ${String(b.quality_db)} dB)` : ""}`],
    ];
    const o = v.orientation?.axes;
    if (o) {
      const det = o[0][0] * (o[1][1] * o[2][2] - o[1][2] * o[2][1]) - o[0][1] * (o[1][0] * o[2][2] - o[1][2] * o[2][0])
        + o[0][2] * (o[1][0] * o[2][1] - o[1][1] * o[2][0]);
      rows.push(["patient axes", `x → ${patientLetters(o[0])}, y → ${patientLetters(o[1])}, z → ${patientLetters(o[2])}`
        + (det < 0 ? " (a reflection: the images are the anatomy's mirror image)" : "")]);
    }
    if (sum.bytes_per_view) rows.push(["bytes", `${mb(sum.bytes_per_view)} per view, ${mb(sum.stored_bytes ?? 0)} in all`]);
    const t = $("factstable");
    for (const [k, val] of rows) {
      const tr = document.createElement("tr");
      for (const x of [k, val]) {
        const td = document.createElement("td");
        td.textContent = x;
        tr.appendChild(td);
      }
      t.appendChild(tr);
    }
  }
  fit();
  new ResizeObserver(fit).observe($("main"));
  $("drawer").onclick = () => document.body.classList.toggle("collapsed");

  const onePixel = new Uint8Array(4);
  // Views between the samples (renderers/lsi.ts, renderers/ortho3.ts).
  const box = { dims: m.volume.dims, spacing: m.volume.spacing };
  const lsi = new LsiRenderer(gl, box);
  /** The view's image at the store's resolution (every frame is drawn here, then presented on
   * the canvas with the zoom), and a smaller one for reduced frames while dragging. */
  const image = new ImageTarget(gl);
  image.target(imgPx);
  const low = new ImageTarget(gl);
  const imageTarget = () => image.target(imgPx);
  /** The image on the canvas, at the screen's device resolution, zoomed about `at`; a closer sample
   * of the region in view over it, where one is drawn (`detail`, below). */
  const present = () => {
    image.present(null, view.width, view.height, at, zoom);
    if (detailOn && region) {
      const [full, x0, y0] = region.window;
      detail.present(null, view.width, view.height, [(at[0] * full - x0) / imgPx, (at[1] * full - y0) / imgPx], (zoom * imgPx) / full, true);
    }
  };
  // Closer samples of a region (docs/server.md, `window`): zoomed past the store's resolution on a
  // sample, once the user rests, the page asks an on-demand server for the region in view at a
  // higher resolution (the store's image size, `full_px` for the whole view) and draws it over
  // the magnified sample; off the sample, or in another view, the sample alone shows again.
  const detail = new ImageTarget(gl);
  /** `onGpu`: the splines on the GPU in the region's renderer. */
  interface Region { id: number; of: number; window: [number, number, number]; mm?: Float32Array; n?: number; splines?: Splines; onGpu?: Splines }
  /** The region's spline renderer, and the TF generation (tfGen) its tables are of. */
  const eaDetail = new SplineRenderer(gl, state.layout);
  let detailTfGen = -1;
  /** The region's MM-PRI texture (MmRenderer draws it in place of the sample's), and the array it holds. */
  let regionMm: { of: Float32Array; tex: Tex } | undefined;
  /** The region's sample held (or on its way), and whether `detail` holds its image of this frame. */
  let region: Region | null = null;
  let detailOn = false;
  const slabSr = new SplineRenderer(gl, "compact");
  const o3Sr = new SplineRenderer(gl, "compact");
  /** The TF generation (tfGen) o3Sr's tables are of. */
  let o3TfGen = -1;
  let o3: Ortho3Renderer | null = null;
  let tfGen = 0;
  const lsiSets = new Map<number, { gen: number; set: SlabSet }>();
  const mmSets = new Map<number, SlabSet>();
  /** How the last frame was made: sample, lsi, mm_slabs, ortho3_view or nearest (no better source yet). */
  let method = "sample";
  let frames = 0;
  const sampleCam = (id: number): Camera => camera(views.get(id)!.direction, views.get(id)!.up);
  const angleTo = (id: number) => (Math.acos(Math.min(1, Math.max(-1, dot(dir, views.get(id)!.direction)))) * 180) / Math.PI;
  const prepSlabs = (id: number) => {
    const e = cache.get(id)!;
    slabSr.setView(e.splines!, e.mm, diameter, { levels });
    slabSr.depth = depthOf(state);
    slabSr.setTf(tfTable(eff, clientTableSize(eff)), eff.tie, eff.density_scale, undefined, eff.points);
    return e;
  };
  /** `f` with the scissor test off (a refinement band's, main.ts `refine`): slab images are whole. */
  const unscissored = <T>(f: () => T): T => {
    const on = gl.isEnabled(gl.SCISSOR_TEST);
    gl.disable(gl.SCISSOR_TEST);
    try {
      return f();
    } finally {
      if (on) gl.enable(gl.SCISSOR_TEST);
    }
  };
  /** The sample's layered slab images for the current TF, made at once (recomputed after a TF edit). */
  const lsiNow = (id: number): SlabSet => {
    const have = lsiSets.get(id);
    if (have && have.gen === tfGen) return have.set;
    const e = prepSlabs(id);
    const set = unscissored(() => lsi.computeLsi(slabSr, sampleCam(id), e.n, WARP.slabs, have?.set));
    lsiSets.set(id, { gen: tfGen, set });
    keepNearest(lsiSets, (x) => x.set);
    return set;
  };
  /** Slab sets still to be made, a band at a time between frames and input (`runSlabs`): the
   * first is under way. A frame that needs one not made yet is drawn another way meanwhile. */
  const slabJobs: { id: number; kind: "lsi" | "mm"; gen: number; job: SlabJob | null }[] = [];
  let slabRows = 16;
  let slabsPrepared = "";
  /** The sample's layered slab images for the current TF, or null while they are being made. */
  const lsiOf = (id: number): SlabSet | null => {
    const have = lsiSets.get(id);
    if (have && have.gen === tfGen) return have.set;
    queueSlabs(id, "lsi");
    return null;
  };
  const queueSlabs = (id: number, kind: "lsi" | "mm") => {
    if (!slabJobs.some((j) => j.id === id && j.kind === kind)) slabJobs.push({ id, kind, gen: tfGen, job: null });
    if (slabJobs.length === 1) setTimeout(runSlabs, 0);
  };
  /** One band of the first slab job (about SLAB_STEP_MS of GPU work, waited for), then the next
   * task; a finished set is kept and the camera drawn again with it. */
  const SLAB_STEP_MS = 30;
  /** When the pointer last moved while dragging the view or a TF point (performance.now()). */
  let lastDragMove = -Infinity;
  const runSlabs = () => {
    const j = slabJobs[0];
    if (!j) return;
    // While a drag moves, its frames come first (a band held each next input back by up to its
    // length): the bands go on once the pointer has rested as long as a refinement waits.
    const since = performance.now() - lastDragMove;
    if (since < DRAG.restMs) {
      setTimeout(runSlabs, DRAG.restMs - since);
      return;
    }
    const e = cache.get(j.id);
    /** A texture no kept set holds. */
    const loose = (t: WebGLTexture) => ![...lsiSets.values()].some((x) => x.set.tex === t) && ![...mmSets.values()].some((x) => x.tex === t);
    if (!e?.splines) {
      // The sample left the cache: its part-made slabs go.
      if (j.job && loose(j.job.set.tex)) gl.deleteTexture(j.job.set.tex);
      slabJobs.shift();
      slabsPrepared = "";
      setTimeout(runSlabs, 0);
      return;
    }
    // Slab images of an older TF start again (in the same texture); MM slabs do not depend on it.
    let again: SlabSet | undefined;
    if (j.kind === "lsi" && j.gen !== tfGen) {
      j.gen = tfGen;
      again = j.job?.set;
      j.job = null;
    }
    const key = `${j.id}:${j.kind === "lsi" ? tfGen : "mm"}`;
    if (slabsPrepared !== key) {
      prepSlabs(j.id);
      slabsPrepared = key;
    }
    j.job ??= j.kind === "lsi" ? lsi.beginLsi(sampleCam(j.id), e.n, WARP.slabs, again ?? lsiSets.get(j.id)?.set) : lsi.beginMmSlabs(sampleCam(j.id), e.n, WARP.slabs);
    const t0 = performance.now();
    lsi.step(j.job, slabSr, slabRows);
    imageTarget();
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, onePixel); // waits for the band
    const ms = performance.now() - t0;
    slabRows = Math.max(4, Math.min(4096, Math.round((slabRows * SLAB_STEP_MS) / Math.max(1, ms))));
    if (j.job.done) {
      slabJobs.shift();
      slabsPrepared = "";
      if (j.kind === "lsi") {
        lsiSets.set(j.id, { gen: tfGen, set: j.job.set });
        keepNearest(lsiSets, (x) => x.set);
      } else {
        mmSets.set(j.id, j.job.set);
        keepNearest(mmSets, (x) => x);
      }
      if (!last && (method === "ortho3_view" || method === "nearest")) redraw();
    }
    if (slabJobs.length) setTimeout(runSlabs, 0);
  };
  /** Slab textures of at most WARP.keepSamples samples: the farthest from the camera go. */
  const keepNearest = <T>(sets: Map<number, T>, tex: (x: T) => SlabSet) => {
    while (sets.size > WARP.keepSamples) {
      const far = [...sets.keys()].sort((a, b) => angleTo(b) - angleTo(a))[0];
      gl.deleteTexture(tex(sets.get(far)!).tex);
      sets.delete(far);
    }
  };
  const mmSlabsOf = (id: number): SlabSet | null => {
    const set = mmSets.get(id);
    if (!set) queueSlabs(id, "mm");
    return set ?? null;
  };
  /** The sample shown, into `target` (the image, or a reduced frame while a TF point is dragged:
   * then emission–absorption reads a draft pre-integration table, SplineRenderer.draft). */
  const drawSample = (target = imageTarget(), draft = false) => {
    if (isSpline(state.mode)) {
      if (!cache.get(shown)?.splines) {
        // The splines of this view are not here yet: fetch them (the MM image stays meanwhile).
        refetch(shown);
        renderer.draw("mip", tf.tie, target);
        return;
      } else {
        if (splinesOf !== shown) {
          const e = cache.get(shown)!;
          ea.setView(e.splines!, e.mm, diameter, { levels });
          splinesOf = shown;
        }
        ea.depth = depthOf(state);
        ea.lmipThreshold = state.thr;
        if (eaTfDirty) {
          ea.setTf(tfTable(eff, clientTableSize(eff)), eff.tie, eff.density_scale, undefined, eff.points);
          eaTfDirty = false;
        }
        ea.draft = draft;
        try {
          ea.draw(state.mode as SplineMode, target);
        } finally {
          ea.draft = false;
        }
        if (cache.get(shown)!.coarse) coarseFrames++;
      }
    } else renderer.draw(state.mode as MmMode, tf.tie, target);
    // The mode itself was drawn (a spline mode's MIP stand-in above is not).
    modeDrawn = true;
  };
  /** The current camera from the best source at hand; returns the method used. */
  /** The current camera from the best source at hand; returns the method used. Off the samples
   * at `scale` < 1 of the canvas's resolution (into `low`, then stretched over the canvas). */
  const drawCamera = (scale: number | "drag" = 1): string => {
    imageTarget();
    drawnScale = 1;
    if (shown >= 0 && angleTo(shown) < ON_SAMPLE_DEG) {
      // Reduced only while a TF point is dragged (a rotation on a sample is one quick frame).
      const s = scale === "drag" ? dragScaleFor("sample") : scale;
      drawnScale = s;
      if (s < 1) drawSample(low.target(Math.max(16, Math.round(imgPx * s))), true);
      else drawSample();
      return "sample";
    }
    // The target once the method is known: reduced for a drag frame (dragScaleFor), else `scale`.
    return drawOff((m) => {
      const s = scale === "drag" ? dragScaleFor(m) : scale;
      drawnScale = s;
      return s < 1 ? low.target(Math.max(16, Math.round(imgPx * s))) : imageTarget();
    });
  };
  /** The scale the last frame was drawn at (1 on the samples). */
  let drawnScale = 1;
  const drawOff = (targetFor: (method: string) => { width: number; height: number; fb: WebGLFramebuffer | null }): string => {
    const cam = camera(dir, defaultUp(dir));
    // The cached samples nearest first (lsi::nearest_samples over them).
    const cached = nearestSamples(dir, avail.filter((v) => cache.get(v.id)), avail.length).map((n) => ({ id: n.view.id, angle: n.angleDeg }));
    if (cached.length && cached[0].angle <= WARP.maxDeg && (state.mode === "emission_absorption" || !isSpline(state.mode))) {
      const near = cached.slice(0, WARP.blend);
      if (!cache.get(near[0].id)!.splines) refetch(near[0].id);
      const ready = near.filter((c) => cache.get(c.id)!.splines);
      if (ready.length) {
        const w = blendWeights(ready.map((c) => c.angle));
        const ea = state.mode === "emission_absorption";
        const sets = ready.map((c) => (ea ? lsiOf(c.id) : mmSlabsOf(c.id)));
        // (Slab sets not made yet: the orthogonal LS-PRIs or the sample as it is, meanwhile.)
        if (sets.every((x) => x !== null)) {
          const src = sets.map((slabs, i) => ({ slabs: slabs!, weight: w[i] }));
          if (ea) {
            lsi.warpLsi(src, cam, targetFor("lsi"));
            return "lsi";
          }
          const mode = state.mode as MmMode;
          lsi.warpMm(mode, src, cam, targetFor("mm_slabs"), (p, unit) => renderer.bindTables(p, mode, tf.tie, unit));
          return "mm_slabs";
        }
      }
    }
    if (o3) {
      const target = targetFor("ortho3_view");
      // Slices every 0.5 voxel; in a reduced frame as far apart as its pixels (at most 8 voxels).
      const step = target.width < imgPx ? Math.min(8, Math.max(0.5, diameter / target.width / Math.min(...o3.box.spacing))) : 0.5;
      if (isSpline(state.mode)) {
        o3Sr.diameter = diameter;
        o3Sr.depth = depthOf(state);
        o3Sr.lmipThreshold = state.thr;
        o3Sr.setLref(o3.segment(cam, "view", step));
        // Its tables again only for a new TF (a rotation keeps them: building them is most of
        // a reduced frame's time on a software GPU).
        if (o3TfGen !== tfGen) {
          o3Sr.setTf(tfTable(eff, clientTableSize(eff)), eff.tie, eff.density_scale, undefined, eff.points);
          o3TfGen = tfGen;
        }
        o3.drawSpline(o3Sr, state.mode as SplineMode, cam, "view", step, target, target.width < imgPx);
      } else o3.drawMm(renderer, state.mode as MmMode, tf.tie, cam, "view", step, target, target.width < imgPx);
      return "ortho3_view";
    }
    imageTarget();
    drawSample();
    return "nearest";
  };
  /** What the auto window and the auto threshold were last taken from (ray maxima, minima or
   * means; means from the MM-PRI until the splines are here). */
  let autoFrom = "";
  let thrFrom = "";
  let winFlat = false;
  let winView = -1;
  /** The window (and lmip's threshold) from the shown view's values, where they are automatic:
   * once per kind of value, not on every rotation (no flicker); `force`: now. */
  const autoContrast = (force = false) => {
    const e = cache.get(shown);
    if (!e || !isGrey(state.mode)) return;
    const full = e.splines && !e.coarse ? e.splines : undefined;
    const kind = state.mode === "minip" ? "min" : state.mode === "average" ? (full ? "mean" : "mean-mm") : "max";
    // A window from values that were all the same (a MinIP through air) is taken again from each new view.
    const needWin = force || !state.win || (state.winAuto && (kind !== autoFrom || (winFlat && shown !== winView)));
    const needThr = state.mode === "lmip" && state.thrAuto && (needWin || thrFrom !== kind);
    if (!needWin && !needThr) return;
    if (needWin) {
      const w = autoWindow(state.mode, e.mm, full);
      state.win = [r4(w.lo), r4(w.hi)];
      const what = kind === "min" ? "minimum" : kind === "max" ? "maximum" : "mean";
      $("wflat").textContent = w.flat
        ? `Every ray of this view has about the same ${what} (${Number(toData(w.lo).toPrecision(4))})` +
          (kind === "min" ? ": a MinIP shows structure only where rays stay inside the object (e.g. along the body axis of a CT)." : ".")
        : "";
      autoFrom = kind;
      winFlat = w.flat;
      winView = shown;
      showWindow();
    }
    if (needThr) {
      state.thr = autoThreshold(e.mm, { lo: state.win![0], hi: state.win![1] });
      thr.value = String(state.thr);
      thrFrom = kind;
    }
    saveHash(encodeState(state));
  };
  /** When the oldest input not yet drawn arrived (a pointer move that drags the view or a TF
   * point; the event's time, on performance.now()'s clock), and each frame's input-to-frame latency. */
  let pendingSince: number | undefined;
  const latency: { method: string; scale: number; ms: number }[] = [];
  const noteInput = (e: PointerEvent) => {
    if (!e.buttons) return;
    pendingSince ??= e.timeStamp;
    lastDragMove = performance.now();
  };
  // (Captured before the editor's own handler, which redraws at once.)
  $("tf").addEventListener("pointermove", noteInput, { capture: true });
  /** The resolution scale of the last frame (1: the canvas's; below 1 while dragging). */
  let lastScale = 1;
  /** Frames while dragging between samples: a frame's time goal, how long the pointer rests before
   * the full-resolution refinement, the smallest scale, and a refinement band's time goal. */
  const DRAG = { budgetMs: 40, restMs: 150, minScale: 1 / 8, bandMs: 40 };
  /** Each off-sample method's frame time at full resolution, estimated from its frames (time over
   * the pixels' share); a drag frame's scale is the largest power of ½ whose estimate fits the
   * goal, and the smallest until a method has been measured. */
  const fullMs = new Map<string, number>();
  const dragScaleFor = (m: string): number => {
    const est = fullMs.get(m);
    if (est === undefined || DRAG.budgetMs <= 0) return DRAG.minScale;
    let s = 1;
    while (s > DRAG.minScale && est * s * s > DRAG.budgetMs) s /= 2;
    return s;
  };
  /** The smallest scale drawn so far in this drag (tests). */
  let dragScale = 1;
  let refineGen = 0;
  let refineRows = 0;
  /** After a reduced frame: the same camera at full resolution, drawn in bands of rows, one per
   * task (each about DRAG.bandMs), so that input is answered between them; a new frame stops it. */
  const refine = () => {
    if (lastScale >= 1) return;
    const gen = ++refineGen;
    const n = imgPx;
    let y = 0;
    // The reduced frame stretched into the image first: the rows not refined yet show it.
    low.present(image.fb, imgPx, imgPx);
    refineRows ||= Math.max(8, n >> 3);
    const band = () => {
      if (gen !== refineGen) return;
      const rows = Math.min(refineRows, n - y);
      const t0 = performance.now();
      imageTarget();
      gl.enable(gl.SCISSOR_TEST);
      // Image row y at the top: GL's rows count from the bottom.
      gl.scissor(0, n - y - rows, n, rows);
      try {
        drawCamera(1);
      } finally {
        gl.disable(gl.SCISSOR_TEST);
      }
      present();
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, onePixel);
      const ms = performance.now() - t0;
      refineRows = Math.max(4, Math.min(n, Math.round((rows * DRAG.bandMs) / Math.max(1, ms))));
      y += rows;
      if (y < n) setTimeout(band, 0);
      else {
        lastScale = 1;
        refined++;
        paintOverlay();
        if (method === "sample") prepareWarp();
      }
    };
    setTimeout(band, 0);
  };
  let refined = 0;
  /** The camera drawn again (not while dragging): off the samples, where full frames proved slow,
   * reduced now and refined soon. */
  const redraw = () => {
    if (dragScale < 1 && !(shown >= 0 && angleTo(shown) < ON_SAMPLE_DEG)) {
      draw("drag");
      clearTimeout(restTimer);
      restTimer = setTimeout(refine, DRAG.restMs);
    } else draw();
  };
  const draw = (scale: number | "drag" = 1) => {
    if (shown < 0 && !o3) return;
    autoContrast();
    const gen = tfGen;
    applyTf();
    refineGen++; // a new frame replaces any refinement under way
    gl.disable(gl.SCISSOR_TEST);
    const t0 = performance.now();
    method = drawCamera(scale);
    lastScale = drawnScale;
    // A whole frame of the sample: the closer sample of the region in view over it, where held.
    detailOn = false;
    if (method === "sample" && lastScale === 1) drawDetail();
    // A reduced frame goes onto the canvas at once (stretched); the image is made whole by `refine`.
    if (lastScale < 1) low.present(null, view.width, view.height, at, zoom);
    else present();
    frames++;
    // Reading one pixel back waits for the frame (gl.finish alone need not, in Chromium).
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, onePixel);
    stats.frameMs = performance.now() - t0;
    // A whole frame of the sample with the tables it had: the estimate a TF drag's scale is from.
    if (method === "sample" && lastScale === 1 && gen === tfGen) fullMs.set("sample", stats.frameMs);
    if (pendingSince !== undefined) {
      latency.push({ method, scale: lastScale, ms: performance.now() - pendingSince });
      if (latency.length > 1000) latency.shift();
      pendingSince = undefined;
    }
    // A reduced frame of an unmoved camera (a TF drag) leaves the overlay for the refinement to
    // repaint: a large 2D canvas cleared and drawn again costs a software GPU tens of ms.
    if (lastScale >= 1 || dir.join() !== overlayDir) paintOverlay();
    document.body.dataset.method = method;
    updateStats();
    if (method === "lsi") setTimeout(precompute, 0);
    if (method === "sample" && lastScale === 1) {
      askRegion();
      prepareWarp();
    }
    zoomNote();
  };
  /** At rest on a sample, its slab images for this mode and TF (layered slab images for
   * emission–absorption, MM slabs for the MM modes) are made ahead, in bands between input, so that
   * a drag away from it warps them from its first frame instead of slicing the orthogonal LS-PRIs
   * while they are made. */
  let warpTimer: ReturnType<typeof setTimeout> | undefined;
  const prepareWarp = () => {
    clearTimeout(warpTimer);
    warpTimer = setTimeout(() => {
      if (shown < 0 || angleTo(shown) >= ON_SAMPLE_DEG || !cache.get(shown)?.splines) return;
      if (state.mode === "emission_absorption") lsiOf(shown);
      else if (!isSpline(state.mode)) mmSlabsOf(shown);
    }, DRAG.restMs);
  };
  /** After a TF edit, the other cached samples' slab images, nearest first, one per idle turn. */
  const precompute = () => {
    if (state.mode !== "emission_absorption") return;
    const next = avail.filter((v) => cache.get(v.id)?.splines && lsiSets.get(v.id)?.gen !== tfGen).sort((a, b) => angleTo(a.id) - angleTo(b.id))[0];
    const fresh = [...lsiSets.values()].filter((x) => x.gen === tfGen).length;
    if (!next || angleTo(next.id) > 4 * WARP.maxDeg || fresh >= WARP.keepSamples) return;
    if (slabJobs.length === 0) lsiOf(next.id);
    setTimeout(precompute, 50);
  };
  const slabBytes = () => [...lsiSets.values()].reduce((a, s) => a + s.set.bytes, 0) + [...mmSets.values()].reduce((a, s) => a + s.bytes, 0);
  const updateStats = () => {
    const v = views.get(shown);
    // The angle of the view shown, not of the nearest sample (it may not be cached yet).
    const at = v ? `view ${v.id} (${v.level < 0 ? "computed on demand" : `level ${v.level}`}), ${angleTo(v.id).toFixed(1)}° from your direction` : "";
    $("angle").textContent = !v ? "" : method === "sample" ? `shown: ${at}` : method === "nearest" ? `shown as it is: ${at}` :
      method === "ortho3_view" ? `your camera, from the orthogonal LS-PRIs; nearest sample ${at}` : `your camera, ${method} warped from ${at}`;
    $("stats").textContent =
      `frame ${stats.frameMs.toFixed(1)} ms · fetched ${(stats.bytes / 1024).toFixed(0)} kB in ${stats.requests} views · ` +
      `cache ${(cache.usedBytes() / 1048576).toFixed(1)} MB · GPU ${((renderer.gpuBytes() + ea.gpuBytes() + slabBytes() + (o3?.gpuBytes() ?? 0)) / 1048576).toFixed(1)} MB · ${method}`;
    drawSphere();
  };
  const show = (id: number) => {
    const e = cache.get(id);
    if (!e) return;
    renderer.setMm(e.mm, e.n);
    shown = id;
    cache.shown(id);
    $("loading").textContent = "";
    redraw();
    document.body.dataset.view = String(id);
    if (modeDrawn && firstModeImageMs < 0) {
      firstModeImageMs = performance.now();
      firstModeImageBytes = stats.bytes;
    }
    if (modeDrawn && !(isSpline(state.mode) && e.coarse) && fullModeImageMs < 0) {
      fullModeImageMs = performance.now();
      fullModeImageBytes = stats.bytes;
    }
    if (firstImageMs < 0) {
      firstImageMs = performance.now();
      firstImageBytes = stats.bytes;
      firstImageSeen();
    }
    // Prefetch tier: the nearest other samples, coarse levels first (cache README).
    const near = avail.filter((v) => v.id !== id).sort((a, b) => dot(b.direction, dir) - dot(a.direction, dir)).slice(0, PREFETCH);
    for (const v of near) cache.want(v.id);
    pump();
  };
  const refetching = new Set<number>();
  const fetched = new Set<number>();
  let firstImageMs = -1;
  let firstImageBytes = 0;
  let firstModeImageMs = -1;
  let modeDrawn = false;
  let firstModeImageBytes = 0;
  /** When the mode's image was first drawn from a view's whole data (in a spline mode, not its base layer alone). */
  let fullModeImageMs = -1;
  let fullModeImageBytes = 0;
  /** Frames of a spline mode drawn from a view's base layer alone. */
  let coarseFrames = 0;
  /** Views whose MM-PRI was shown ahead of their splines. */
  const earlyBytes = new Map<number, number>();
  const refetch = (id: number) => {
    if (refetching.has(id)) return;
    if (deriveHeld(id, true)) {
      draw();
      return;
    }
    refetching.add(id);
    $("loading").textContent = `loading the splines of view ${id}…`;
    stats.requests++;
    post(Object.freeze({ seq: ++seq, storeUrl: ds.url, manifest: m, viewId: id, splines: true }) satisfies FetchRequest);
  };
  /** A view obtained (from the worker, or derived here): cached, shown if it is the one wanted. */
  const deliver = (id: number, data: { mm: Float32Array; n: number; splines?: Splines; coarse?: boolean }) => {
    if (!data.coarse) refetching.delete(id);
    fetched.add(id);
    if (cache.get(id)?.coarse) forgetSplines(id);
    cache.done(id, data, data.mm.byteLength + (data.splines ? data.splines.knots.byteLength + data.splines.index.byteLength : 0));
    cache.evict(dir);
    if (id === wanted) show(id);
  };
  /** A view's splines replaced (its base layer by the whole): what was made from the old ones goes. */
  const forgetSplines = (id: number) => {
    if (splinesOf === id) splinesOf = -1;
    const l = lsiSets.get(id);
    if (l) gl.deleteTexture(l.set.tex);
    lsiSets.delete(id);
    const mmSet = mmSets.get(id);
    if (mmSet) gl.deleteTexture(mmSet.tex);
    mmSets.delete(id);
  };
  /** A derived antipode (store format 3) whose stored view is held: made here, no download. */
  const partnerHeld = (id: number, splines: boolean) => {
    const src = storedView(m, id);
    const held = src.antipode ? cache.get(src.id) : undefined;
    return held && !(splines && (!held.splines || held.coarse)) ? held : undefined;
  };
  const deriveHeld = (id: number, splines: boolean): boolean => {
    const held = partnerHeld(id, splines);
    if (!held) return false;
    deliver(id, { mm: antipodeMm(held.mm, held.n), n: held.n,
                  splines: held.splines && antipodeSplines({ ...held.splines, knots: held.splines.knots.slice() }, diameter) });
    return true;
  };
  let o3Asked = false;
  /** Prefetches under way (view → request seq): given up when the user turns to a view not held. */
  const prefetches = new Map<number, number>();
  /** Views whose prefetch was given up (tests). */
  const cancelled: number[] = [];
  const pump = () => {
    // The view wanted goes alone while its data arrives (its splines too, after its MM-PRI, in a
    // spline mode): the prefetches and the orthogonal LS-PRIs wait, so as not to share its link.
    const arriving = refetching.has(wanted);
    // A view derived here frees its slot at once (no reply will come to pump again): go on
    // until every started view went to the worker.
    for (let again = true; again; ) {
      again = false;
      for (const id of cache.next(dir, arriving)) {
        if (deriveHeld(id, isSpline(state.mode))) {
          again = true;
          continue;
        }
        const s = request(id);
        if (id !== cache.visible) prefetches.set(id, s);
      }
    }
    // The orthogonal LS-PRIs, for views no cached sample is near enough to warp to: once the
    // first view is in.
    if (m.build.ortho3 && !o3Asked && firstImageMs >= 0 && cache.idleFor(arriving)) {
      o3Asked = true;
      stats.requests++;
      post(Object.freeze({ seq: ++seq, storeUrl: ds.url, manifest: m, viewId: -1, splines: false, ortho3: true }) satisfies FetchRequest);
    }
  };
  worker.onmessage = (e: MessageEvent<FetchReply>) => {
    const r = e.data;
    if (region && r.viewId === region.id) return regionReply(r);
    if ("progress" in r) {
      if (r.viewId === wanted && $("loading").textContent) $("loading").textContent = `loading view ${r.viewId}… ${(r.progress / 1024).toFixed(0)} kB`;
      return;
    }
    if (!r.ok) prefetches.delete(r.viewId);
    if (!r.ok && r.cancelled) {
      // A prefetch given up for a view the user turned to: wanted again later.
      refetching.delete(r.viewId);
      cache.requeue(r.viewId);
      pump();
      return;
    }
    if (!r.ok) {
      cache.failed(r.viewId, r.error);
      refetching.delete(r.viewId);
      const transient = isTransient(r.error);
      showError(transient ? `${r.error} Trying again…` : r.error, transient);
      if (transient) {
        // Tried again after 1, 2, 4 … 30 s while it is still wanted (the page's view or one near it).
        const tries = (retries.get(r.viewId) ?? 0) + 1;
        retries.set(r.viewId, tries);
        setTimeout(() => {
          if (cache.entries.get(r.viewId)?.state !== "failed") return;
          cache.want(r.viewId);
          pump();
        }, Math.min(30000, 1000 * 2 ** (tries - 1)));
      }
      return;
    }
    retries.delete(r.viewId);
    clearError(true);
    if ("stage" in r) {
      // Progressive delivery. A view's MM-PRI ahead of its splines: the MM modes' image, and in
      // a spline mode a MIP while the splines arrive (they are on their way: not asked again).
      // Then the base layer of its splines: a coarse image of the spline modes.
      const e = cache.get(r.viewId);
      stats.marks[`first_${r.stage}`] ??= performance.now();
      if (r.stage === "mm" ? !e : !e?.splines || e.coarse) {
        stats.bytes += r.bytes - (earlyBytes.get(r.viewId) ?? 0);
        earlyBytes.set(r.viewId, r.bytes);
        refetching.add(r.viewId);
        if (r.stage === "mm") {
          cache.done(r.viewId, { mm: r.mm, n: r.n }, r.mm.byteLength);
          if (r.viewId === wanted) show(r.viewId);
        } else deliver(r.viewId, { mm: r.mm, n: r.n, splines: r.splines, coarse: true });
        updateStats();
      }
      return;
    }
    if ("ortho3" in r) {
      stats.bytes += r.bytes;
      o3 = new Ortho3Renderer(gl, box, r.ortho3);
      draw();
      return;
    }
    // A view's bytes (those of its MM-PRI counted when it came ahead).
    prefetches.delete(r.viewId);
    stats.bytes += r.bytes - (earlyBytes.get(r.viewId) ?? 0);
    if (earlyBytes.has(r.viewId)) earlyBytes.set(r.viewId, 0);
    stats.marks.first_reply ??= performance.now();
    deliver(r.viewId, { mm: r.mm, n: r.n, splines: r.splines });
    pump();
    updateStats();
  };
  const goTo = (d: V3) => {
    dir = d;
    state.dir = d;
    saveHash(encodeState(state));
    const near = nearest(d, avail);
    wanted = near.id;
    if (cache.get(near.id)) show(near.id);
    else {
      $("loading").textContent = `loading view ${near.id}…`;
      cache.visible = near.id;
      cache.want(near.id);
      // It needs the link (unless it is made here from its held antipode): the prefetches under
      // way give way; they are fetched again later.
      if (!partnerHeld(near.id, isSpline(state.mode))) {
        for (const [id, s] of prefetches) {
          if (id === near.id) continue;
          prefetches.delete(id);
          cancelled.push(id);
          worker.postMessage({ cancel: s } satisfies CancelRequest);
        }
      }
      pump();
    }
    updateStats();
    askOnDemand();
  };

  // On-demand samples (seed Fig. 8a): where the user stops and no stored sample is near enough
  // to warp, the server computes one; the page says so, with the queue position, and shows the
  // new sample when it is written (other clients find it in the manifest).
  const clientId = globalThis.crypto?.randomUUID?.() ?? `c${Math.random().toString(36).slice(2)}`;
  let odTimer: ReturnType<typeof setTimeout> | undefined;
  let odJob: ViewJob | null = null;
  /** Every message the page showed about on-demand samples (test hook). */
  const odSaid: string[] = [];
  const odSay = (msg: string) => {
    $("loading").textContent = msg;
    if (odSaid[odSaid.length - 1] !== msg) odSaid.push(msg);
  };
  const askOnDemand = () => {
    if (!m.ondemand?.enabled) return;
    clearTimeout(odTimer);
    odTimer = setTimeout(async () => {
      if (nearest(dir, avail).angleDeg <= WARP.maxDeg) return;
      const at = dir;
      try {
        let job = await requestView(ds.name, at, defaultUp(at), clientId);
        odJob = job;
        while (job.status === "queued" || job.status === "running") {
          odSay(job.status === "queued" ? `computing a view sample here… (${job.position ?? 0} ahead in the queue)` : "computing a view sample here…");
          await new Promise((r) => setTimeout(r, ONDEMAND.pollMs));
          if (odJob?.job !== job.job) return; // a newer request took over
          job = await viewJob(ds.name, job.job);
          odJob = job;
        }
        if (job.status === "done" && job.view) {
          if (!views.has(job.view.id)) avail.push(addView(job.view));
          odSay("");
          // Show it if the user is still nearest to it (else it waits in the list for later).
          if (nearest(dir, avail).id === job.view.id) goTo(dir);
          else updateStats();
        } else if (job.status === "failed") odSay(`the server could not compute a view sample here: ${job.error ?? "unknown error"}`);
      } catch (err) {
        odSay(`on-demand view sample: ${err instanceof Error ? err.message : String(err)}`);
      }
    }, ONDEMAND.debounceMs);
  };

  /** The closer sample the view in sight wants: [full_px, x0, y0] with the region in view (and a
   * tenth of it on each side) in the store's image size, or null where none would add detail. */
  const regionWindow = (): [number, number, number] | null => {
    if (!m.ondemand?.enabled || shown < 0 || method !== "sample") return null;
    const full = Math.min(16384, Math.round((imgPx * zoom) / 1.2));
    if (full < 1.5 * imgPx) return null;
    const corner = (c: number) => Math.min(full - imgPx, Math.max(0, Math.round(c * full - imgPx / 2)));
    return [full, corner(at[0]), corner(at[1])];
  };
  /** Whether `r` shows the region in view of the sample shown at no less than 0.8 of `w`'s detail. */
  const covers = (r: Region, w: [number, number, number]) => {
    const [full, x0, y0] = r.window;
    const inside = (c: number, o: number) => c - 0.5 / zoom >= o / full - 1e-6 && c + 0.5 / zoom <= (o + imgPx) / full + 1e-6;
    return r.of === shown && full >= 0.8 * w[0] && inside(at[0], x0) && inside(at[1], y0);
  };
  let regionTimer: ReturnType<typeof setTimeout> | undefined;
  let regionJob = -1;
  const askRegion = () => {
    clearTimeout(regionTimer);
    if (!m.ondemand?.enabled) return;
    regionTimer = setTimeout(async () => {
      const w = regionWindow();
      if (!w || (region && covers(region, w))) return;
      const of = shown;
      const v = views.get(of)!;
      try {
        // Its own client name: a region's request and a view's (askOnDemand) do not replace each other.
        let job = await requestView(ds.name, v.direction, v.up, `${clientId}/zoom`, w);
        const mine = (regionJob = job.job);
        while (job.status === "queued" || job.status === "running") {
          odSay("computing a closer sample of this region…");
          await new Promise((r) => setTimeout(r, ONDEMAND.pollMs));
          if (regionJob !== mine) return; // the user zoomed or panned on: a newer request took over
          job = await viewJob(ds.name, job.job);
        }
        if (job.status === "failed") odSay(`the server could not compute a closer sample: ${job.error ?? "unknown error"}`);
        else odSay("");
        if (job.status !== "done" || !job.view?.window || shown !== of) return;
        region = { id: job.view.id, of, window: job.view.window };
        fetchRegion();
      } catch (err) {
        odSay(`closer sample: ${err instanceof Error ? err.message : String(err)}`);
      }
    }, ONDEMAND.debounceMs);
  };
  const fetchRegion = () => {
    if (!region) return;
    stats.requests++;
    post(Object.freeze({ seq: ++seq, storeUrl: ds.url, manifest: m, viewId: region.id, splines: isSpline(state.mode) }) satisfies FetchRequest);
  };
  /** The region's sample arrived from the worker (its whole reply; the early stages are not drawn). */
  const regionReply = (r: FetchReply) => {
    if ("progress" in r || "stage" in r || "ortho3" in r || !region) return;
    if (!r.ok) {
      odSay(`closer sample: ${r.error}`);
      return;
    }
    stats.bytes += r.bytes;
    region.mm = r.mm;
    region.n = r.n;
    if (r.splines) region.splines = r.splines;
    if (region.of === shown) draw();
  };
  /** The region's image in this mode and TF into `detail`, with the renderers of the sample
   * (the shown view's data goes back on them at once, or with its next spline frame). */
  const drawDetail = () => {
    if (!region || region.of !== shown || !region.mm) return;
    if (isSpline(state.mode) && !region.splines) {
      region.mm = undefined; // fetched again with its splines
      fetchRegion();
      return;
    }
    const target = detail.target(imgPx);
    if (isSpline(state.mode)) {
      // A renderer of its own: the region's splines and its tables stay on the GPU beside the
      // sample's (uploaded once per reply, built once per TF), not made again on every frame.
      if (region.onGpu !== region.splines) {
        eaDetail.setView(region.splines!, region.mm, diameter, { levels });
        region.onGpu = region.splines;
      }
      if (detailTfGen !== tfGen) {
        eaDetail.setTf(tfTable(eff, clientTableSize(eff)), eff.tie, eff.density_scale, undefined, eff.points);
        detailTfGen = tfGen;
      }
      eaDetail.depth = depthOf(state);
      eaDetail.lmipThreshold = state.thr;
      eaDetail.draw(state.mode as SplineMode, target);
    } else {
      if (regionMm?.of !== region.mm) regionMm = { of: region.mm, tex: upload(gl, "rg32f", region.n!, region.n!, region.mm, regionMm?.tex) };
      const sampleMm = renderer.mm;
      renderer.mm = regionMm.tex;
      try {
        renderer.draw(state.mode as MmMode, tf.tie, target);
      } finally {
        renderer.mm = sampleMm;
      }
    }
    detailOn = true;
  };

  // TF edits: new tables only, no request.
  const tfChanged = () => {
    applyTf();
    updateUndo();
    if (!editor.dragging) {
      saveHash(encodeState(state));
      draw();
      return;
    }
    // A TF point dragged: one reduced frame per animation frame (moves in between merge into it),
    // refined at full resolution once the pointer rests.
    if (!tfPending) {
      tfPending = true;
      requestAnimationFrame(() => {
        tfPending = false;
        draw("drag");
        clearTimeout(restTimer);
        restTimer = setTimeout(() => {
          // The URL follows the TF once the pointer rests (each update costs ms on every move).
          saveHash(encodeState(state));
          refine();
        }, DRAG.restMs);
      });
    }
  };
  let tfPending = false;
  const updateUndo = () => {
    $<HTMLButtonElement>("undo").disabled = !editor.canUndo;
    $<HTMLButtonElement>("redo").disabled = !editor.canRedo;
  };
  updateUndo();
  editor.onChange = (pts) => {
    tf = { ...tf, points: pts };
    updateUndo();
    state.points = pts;
    state.tf = "custom";
    presetSel.value = "custom";
    tfChanged();
  };
  let lastPreset = presets.has(state.tf) ? state.tf : base.name;
  presetSel.onchange = () => {
    const p = presets.get(presetSel.value);
    if (!p) return;
    editor.set(p.points);
    tf = { ...p, tie: tf.tie };
    lastPreset = p.name;
    state.tf = p.name;
    state.density = undefined;
    density.value = String(tf.density_scale);
    density.removeAttribute("aria-invalid");
    state.points = undefined;
    presetSel.value = p.name;
    tfChanged();
  };
  $("tfreset").onclick = () => {
    // Back to the preset's points (undoable); a custom TF goes back to the page's first preset.
    const p = presets.get(lastPreset) ?? base;
    editor.set(p.points);
    tf = { ...tf, points: p.points, density_scale: p.density_scale };
    state.tf = p.name;
    state.points = undefined;
    state.density = undefined;
    presetSel.value = p.name;
    density.value = String(tf.density_scale);
    density.removeAttribute("aria-invalid");
    tfChanged();
  };
  $("undo").onclick = () => editor.undo();
  $("redo").onclick = () => editor.redo();
  window.addEventListener("keydown", (e) => {
    const t = e.target as HTMLElement;
    if (!(e.ctrlKey || e.metaKey) || e.key.toLowerCase() !== "z" || ["INPUT", "SELECT", "TEXTAREA"].includes(t.tagName)) return;
    e.preventDefault();
    if (e.shiftKey) editor.redo();
    else editor.undo();
  });
  density.onchange = () => {
    const v = Number(density.value);
    if (valid(density, density.value.trim() !== "" && Number.isFinite(v) && v >= 0, "a density of 0 or more")) {
      tf = { ...tf, density_scale: v };
      state.density = v;
      tfChanged();
    }
  };
  tieSel.onchange = () => {
    tf = { ...tf, tie: tieSel.value as "smaller" | "larger" };
    state.tie = tf.tie;
    tfChanged();
  };
  depthSel.onchange = () => {
    state.depth = depthSel.value;
    state.dparams = undefined;
    showDepth();
    saveHash(encodeState(state));
    draw();
  };
  thr.onchange = () => {
    const v = Number(thr.value);
    if (valid(thr, thr.value.trim() !== "" && Number.isFinite(v) && v >= 0 && v <= 1, "an intensity from 0 to 1")) {
      state.thr = v;
      state.thrAuto = false;
      saveHash(encodeState(state));
      draw();
    }
  };
  layoutSel.onchange = () => {
    // A layout is a set of programs and textures: start again with it.
    state.layout = layoutSel.value as "compact" | "tiled";
    reloadWith(encodeState(state));
  };
  $("thrauto").onclick = () => {
    state.thrAuto = true;
    thrFrom = "";
    autoContrast();
    draw();
  };
  const windowEdited = () => {
    const a = fromData(Number(wlo.value));
    const b = fromData(Number(whi.value));
    const num = (el: HTMLInputElement) => el.value.trim() !== "" && Number.isFinite(Number(el.value));
    const okA = valid(wlo, num(wlo) && a >= 0 && a < 1, `a value from ${vlo} to ${vhi}, below the high end`);
    const okB = valid(whi, num(whi) && b > 0 && b <= 1 && (!okA || b > a), `a value from ${vlo} to ${vhi}, above the low end`);
    if (!okA || !okB || !(a < b)) return;
    state.win = [r4(a), r4(b)];
    state.winAuto = false;
    $("wflat").textContent = "";
    saveHash(encodeState(state));
    draw();
  };
  wlo.onchange = windowEdited;
  whi.onchange = windowEdited;
  $("wauto").onclick = () => {
    state.winAuto = true;
    autoContrast(true);
    draw();
  };
  intensitySel.onchange = () => {
    state.intensity = intensitySel.value as "window" | "tf";
    showControls();
    saveHash(encodeState(state));
    draw();
  };
  /** Only the controls the mode uses (data-show: grey, tf, density, tie, depth, lmip). */
  const showControls = () => {
    const md = state.mode;
    const on: Record<string, boolean> = {
      grey: isGrey(md),
      tf: !isGrey(md) || state.intensity === "tf",
      density: ["emission", "absorption", "emission_absorption"].includes(md),
      tie: md === "mop",
      depth: md === "dsmip" || md === "dsmip_simple",
      lmip: md === "lmip",
    };
    document.querySelectorAll<HTMLElement>("[data-show]").forEach((el) => (el.style.display = on[el.dataset.show!] ? "" : "none"));
    $("wlset").style.display = state.intensity === "window" ? "" : "none";
    $("wflat").style.display = state.intensity === "window" ? "" : "none";
    $("modeabout").textContent = MODE_INFO[md]?.about ?? "";
  };
  showControls();
  const paintBackground = () => (view.style.background = backgroundOf(state.mode));
  paintBackground();
  modeSel.onchange = () => {
    state.mode = modeSel.value;
    showControls();
    paintBackground();
    saveHash(encodeState(state));
    draw();
  };

  // Trackball: drag rotates (every frame shows the current camera); on release the nearest sample is
  // fetched. `n` jumps to the nearest sample. Wheel zooms, shift-drag pans.
  /** Zoom `z` and centre `c` (clamped: the image's centre stays on the screen): presented at
   * once from the image held (no new frame), kept in the URL, the note updated. */
  const setView2d = (z: number, c: [number, number]) => {
    zoom = Math.min(ZOOM.max, Math.max(ZOOM.min, z));
    at = [Math.min(1, Math.max(0, c[0])), Math.min(1, Math.max(0, c[1]))];
    state.zoom = Math.round(zoom * 1000) / 1000;
    state.at = [Math.round(at[0] * 1e4) / 1e4, Math.round(at[1] * 1e4) / 1e4];
    saveHash(encodeState(state));
    if (shown >= 0 || o3) present();
    paintOverlay();
    zoomNote();
    askRegion();
  };
  /** What the zoom shows: past 2 screen pixels per ray the store's resolution shows (or a closer
   * sample of the region in view, where the server computes one). */
  const zoomNote = () => {
    const per = (zoom * view.width) / imgPx;
    const full = detailOn && region ? region.window[0] : 0;
    $("zoomnote").textContent = full
      ? `zoom ${zoom.toFixed(1)}×: a closer sample of this region (the view at ${full} px)` +
        ((zoom * view.width) / full > 2 ? `; each of its rays covers ${((zoom * view.width) / full).toFixed(1)} screen pixels` : "")
      : zoom > 1 && per > 2
      ? `zoom ${zoom.toFixed(1)}×: each ray of the ${imgPx} px view covers ${per.toFixed(1)} screen pixels (the store's resolution)` +
        (m.ondemand?.enabled ? (method === "sample" ? "; a closer sample of this region is asked for when you rest." : ".") : "; a store built with a larger --image-px shows more detail.")
      : "";
  };
  $<HTMLInputElement>("showoverlay").onchange = (e) => {
    overlayOn = (e.target as HTMLInputElement).checked;
    paintOverlay();
  };
  let last: [number, number] | null = null;
  let panning = false;
  view.addEventListener("pointerdown", (e) => {
    last = [e.clientX, e.clientY];
    panning = e.shiftKey;
    view.setPointerCapture(e.pointerId);
  });
  view.addEventListener("pointermove", (e) => {
    if (!last) return;
    const [dx, dy] = [e.clientX - last[0], e.clientY - last[1]];
    last = [e.clientX, e.clientY];
    if (panning) {
      const w = view.getBoundingClientRect().width;
      setView2d(zoom, [at[0] - dx / (w * zoom), at[1] - dy / (w * zoom)]);
      return;
    }
    dir = drag(dir, defaultUp(dir), dx * 0.01, dy * 0.01);
    // Every move draws the current camera: warped slabs or the orthogonal LS-PRIs between samples.
    noteInput(e);
    if (!pending) {
      pending = true;
      requestAnimationFrame(dragFrame);
    }
  });
  let pending = false;
  /** A drag frame: off the samples at the scale that keeps a frame within DRAG.budgetMs (halved
   * after a slow frame, doubled after a quick one), refined to full resolution once the pointer
   * rests; each frame's input-to-frame latency is kept (test hook `dragLatency`). */
  const dragFrame = () => {
    pending = false;
    draw("drag");
    if (method !== "sample" && method !== "nearest") {
      fullMs.set(method, stats.frameMs / (lastScale * lastScale));
      dragScale = lastScale;
    }
    clearTimeout(restTimer);
    restTimer = setTimeout(refine, DRAG.restMs);
  };
  let restTimer: ReturnType<typeof setTimeout> | undefined;
  view.addEventListener("pointerup", () => {
    // The view stays where the user left it; the nearest sample is fetched meanwhile.
    if (last && !panning) goTo(dir);
    last = null;
  });
  view.addEventListener("wheel", (e) => {
    e.preventDefault();
    // About the cursor: the image point under it stays under it.
    const r = view.getBoundingClientRect();
    const s: [number, number] = [(e.clientX - r.left) / r.width, (e.clientY - r.top) / r.height];
    const p = [at[0] + (s[0] - 0.5) / zoom, at[1] + (s[1] - 0.5) / zoom];
    const z = Math.min(ZOOM.max, Math.max(ZOOM.min, zoom * Math.exp(-e.deltaY * 0.001)));
    setView2d(z, [p[0] - (s[0] - 0.5) / z, p[1] - (s[1] - 0.5) / z]);
  });
  /** The image as the screen shows it: composited over the mode's background (opaque), or
   * with its alpha when `transparent` is ticked. */
  const screenshot = (): Promise<Blob | null> => {
    draw(); // the drawing buffer is read right after a frame
    const out = document.createElement("canvas");
    out.width = view.width;
    out.height = view.height;
    const c = out.getContext("2d")!;
    if (!$<HTMLInputElement>("shotalpha").checked) {
      c.fillStyle = backgroundOf(state.mode);
      c.fillRect(0, 0, out.width, out.height);
    }
    c.drawImage(view, 0, 0);
    // What the screen shows over the image: the overlay, scaled to the image's pixels.
    if (overlayOn) c.drawImage(overlay, 0, 0, out.width, out.height);
    return new Promise((done) => out.toBlob(done, "image/png"));
  };
  const shot = () => {
    void screenshot().then((b) => {
      if (!b) return;
      const a = document.createElement("a");
      a.href = URL.createObjectURL(b);
      a.download = `pixelray-${ds.name}-view${shown}-${state.mode}.png`;
      a.click();
    });
  };
  $("shot").onclick = shot;
  const help = $("help");
  $("helpbtn").onclick = () => (help.style.display = help.style.display === "block" ? "none" : "block");
  $("errorclose").onclick = () => clearError(false);
  window.addEventListener("keydown", (e) => {
    if (e.key === "Escape") {
      help.style.display = "none";
      return;
    }
    // Keys in a form control are the control's (arrows move a select's choice, not the camera).
    const t = e.target as HTMLElement;
    if (["INPUT", "SELECT", "TEXTAREA", "BUTTON"].includes(t.tagName) || t.isContentEditable) return;
    const step = (5 * Math.PI) / 180;
    const up = defaultUp(dir);
    if (e.key === "?") help.style.display = help.style.display === "block" ? "none" : "block";
    else if (e.key === "m") {
      const i = (MODES.indexOf(state.mode) + 1) % MODES.length;
      modeSel.value = MODES[i];
      modeSel.onchange!(new Event("change"));
    } else if (e.key === "r") {
      setView2d(1, [0.5, 0.5]);
    } else if (e.key === "s") shot();
    else if (e.key === "n") goTo(views.get(nearest(dir, avail).id)!.direction);
    else if (e.key === "ArrowLeft") goTo(drag(dir, up, -step, 0));
    else if (e.key === "ArrowRight") goTo(drag(dir, up, step, 0));
    else if (e.key === "ArrowUp") goTo(drag(dir, up, 0, -step));
    else if (e.key === "ArrowDown") goTo(drag(dir, up, 0, step));
  });

  // The view-sphere map (equirectangular).
  const sphere = $<HTMLCanvasElement>("sphere");
  const drawSphere = () => {
    const c = uiContext2d(sphere);
    const { width: w, height: h } = sphere;
    c.fillStyle = "#000";
    c.fillRect(0, 0, w, h);
    const at = (d: V3): [number, number] => [((Math.atan2(d[1], d[0]) / Math.PI + 1) / 2) * w, (Math.acos(Math.max(-1, Math.min(1, d[2]))) / Math.PI) * h];
    for (const v of views.values()) {
      const e = cache.entries.get(v.id);
      c.fillStyle = v.id === shown ? "#fff" : e?.state === "fetching" || e?.state === "queued" ? "#fa0" : e?.data ? "#4c4" : v.level < 0 ? "#4cf" : "#555";
      const [x, y] = at(v.direction);
      c.fillRect(x - 2, y - 2, 4, 4);
    }
    const [x, y] = at(dir);
    c.strokeStyle = "#f44";
    c.beginPath();
    c.moveTo(x - 5, y);
    c.lineTo(x + 5, y);
    c.moveTo(x, y - 5);
    c.lineTo(x, y + 5);
    c.stroke();
  };

  // Test hooks (the browser tests read the canvas and the fetch counters).
  (window as unknown as Record<string, unknown>).__pixelray = {
    stats,
    state,
    shownView: () => shown,
    /** The camera's direction (test hook). */
    direction: () => [...dir],
    /** The patient directions the overlay writes at the image's edges, or null (test hook). */
    edgeLabels: () => {
      const cam = camera(dir, defaultUp(dir));
      return m.volume.orientation ? edgeLabels(cam.right, cam.up, m.volume.orientation.axes) : null;
    },
    /** Alpha range of the screenshot's pixels, [min, max] (test hook). */
    screenshotAlpha: async () => {
      const b = await screenshot();
      const img = await createImageBitmap(b!);
      const c = new OffscreenCanvas(img.width, img.height).getContext("2d")!;
      c.drawImage(img, 0, 0);
      const px = c.getImageData(0, 0, img.width, img.height).data;
      let lo = 255;
      let hi = 0;
      for (let i = 3; i < px.length; i += 4) {
        lo = Math.min(lo, px[i]);
        hi = Math.max(hi, px[i]);
      }
      return [lo, hi];
    },
    idle: () => refetching.size === 0 && ![...cache.entries.values()].some((e) => e.state === "queued" || e.state === "fetching"),
    fetchedViews: () => [...fetched],
    firstImageMs: () => firstImageMs,
    /** The store data fetched when the first image was drawn. */
    firstImageBytes: () => firstImageBytes,
    requestLog: () => requestLog,
    cancelledViews: () => cancelled,
    /** When the first image of the page's mode was drawn (in a spline mode, with its splines). */
    firstModeImageMs: () => firstModeImageMs,
    earlyViews: () => [...earlyBytes.keys()],
    /** The store data fetched when the mode's first image was drawn. */
    firstModeImageBytes: () => firstModeImageBytes,
    /** The same for the mode's image from a view's whole data (a spline mode's base layer alone does not count). */
    fullModeImageMs: () => fullModeImageMs,
    fullModeImageBytes: () => fullModeImageBytes,
    /** Whether the shown view's splines are its base layer alone. */
    coarseShown: () => Boolean(cache.get(shown)?.coarse),
    coarseFrames: () => coarseFrames,
    /** Best of `reps` frames of the current mode (tables already built), ms. */
    timeFrame: (reps: number) => {
      let best = Infinity;
      for (let i = 0; i < reps; i++) {
        draw();
        best = Math.min(best, stats.frameMs);
      }
      return best;
    },
    /** GPU bytes of the shown view in each layout: MM-PRI texture, compact knots + index, tiled stack + index. */
    viewBytes: () => {
      const e = cache.get(shown);
      if (!e) return null;
      const n = e.n;
      const out: Record<string, number> = { mm: n * n * 8 };
      if (e.splines) {
        const k = e.splines.knots.length / 2;
        out.compact = Math.ceil(k / 4096) * 4096 * 8 + n * n * 8;
        const st = tiledStack(e.splines, 16, 64);
        out.tiled = st.width * st.height * 8 + n * n * 8;
        out.knots = k;
      }
      return out;
    },
    setMode: (md: string) => {
      modeSel.value = md;
      modeSel.onchange!(new Event("change"));
    },
    splinesShown: () => isSpline(state.mode) && splinesOf === shown && !eaTfDirty && !cache.get(shown)?.coarse,
    setTfPoints: (pts: TfPoint[]) => editor.onChange(pts),
    rotate: (dx: number, dy: number) => goTo(drag(dir, defaultUp(dir), dx, dy)),
    /** One trackball step (as a pointer move): the frame is drawn at once. */
    dragBy: (dx: number, dy: number) => {
      dir = drag(dir, defaultUp(dir), dx, dy);
      state.dir = dir;
      saveHash(encodeState(state));
      const before = frames;
      draw();
      return { method, frames, drew: frames - before, direction: dir, up: defaultUp(dir) };
    },
    goToView: (id: number) => goTo(views.get(id)!.direction),
    /** Best of `reps` recomputations of the shown sample's slab images (as after a TF edit), ms. */
    timeLsi: (reps: number) => {
      let best = Infinity;
      for (let i = 0; i < reps; i++) {
        lsiSets.delete(shown);
        const t0 = performance.now();
        lsiNow(shown);
        gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, onePixel);
        best = Math.min(best, performance.now() - t0);
      }
      return best;
    },
    method: () => method,
    /** Fetch and decode view `id` (MM + LS-PRI) in a fresh worker, `reps` times: each run's times (ms)
     * from the request to the reply, in the worker, and to the last file's arrival. */
    timeDecode: async (id: number, reps: number) => {
      const w = wireWorker(spawnFetchWorker());
      const runs: Record<string, number>[] = [];
      try {
        for (let i = 0; i < reps; i++) {
          const t0 = performance.now();
          const rep = await new Promise<FetchReply>((res) => {
            // The whole view: not its progress, nor its MM-PRI sent ahead.
            w.onmessage = (e: MessageEvent<FetchReply>) => { if (!("progress" in e.data) && !("stage" in e.data)) res(e.data); };
            w.postMessage(Object.freeze({ seq: i, storeUrl: ds.url, manifest: m, viewId: id, splines: true }) satisfies FetchRequest);
          });
          if ("progress" in rep) continue;
          if (!rep.ok) throw new Error(rep.error);
          if ("ortho3" in rep || "stage" in rep) throw new Error("not a view's whole reply");
          runs.push({ reply_ms: performance.now() - t0, worker_ms: rep.ms, fetch_ms: rep.fetchMs, bytes: rep.bytes, knots: (rep.splines?.knots.length ?? 0) / 2 });
        }
      } finally {
        w.terminate();
      }
      return runs;
    },
    frames: () => frames,
    camera: () => ({ direction: dir, up: defaultUp(dir) }),
    ortho3Ready: () => o3 !== null,
    viewDirection: (id: number) => views.get(id)!.direction,
    /** On-demand samples: the last request's state, the ones known, and what the page says. */
    /** The closer sample of a region: its id and window, and whether it is drawn now. */
    region: () => ({ id: region?.id ?? -1, window: region?.window ?? null, shown: detailOn }),
    /** The region's image as drawn (RGBA8, rows from the bottom). */
    regionPixels: () => Array.from(detail.read()),
    setView2d: (z: number, c: [number, number]) => setView2d(z, c),
    ondemand: () => ({ enabled: !!m.ondemand?.enabled, job: odJob, views: avail.filter((v) => v.id >= ONDEMAND_BASE).map((v) => v.id),
                       said: odSaid }),
    /** Input-to-frame latencies of the drag frames so far (method, resolution scale, ms); `clear` empties the list. */
    dragLatency: (clear = false) => {
      const out = latency.slice();
      if (clear) latency.length = 0;
      return out;
    },
    /** What the renderers have uploaded and built so far (a frame that repeats a camera and TF redoes none). */
    rendererWork: () => ({ sample: { ...ea.work }, ortho3: { ...o3Sr.work }, region: { ...eaDetail.work }, mmUploads: renderer.uploads }),
    /** The drag frames' time goal (ms; 0 forces the smallest scale), for tests. */
    setDragBudget: (ms: number) => {
      DRAG.budgetMs = ms;
      dragScale = ms === 0 ? DRAG.minScale : 1;
      fullMs.clear();
    },
    /** The view's image size: the store's pixels (the canvas has the screen's). */
    imagePx: () => imgPx,
    /** Whether no slab set is being made. */
    slabsIdle: () => slabJobs.length === 0,
    /** Whether the last frame is at full resolution, and how many refinements finished. */
    refineState: () => ({ scale: lastScale, refined, dragScale }),
    /** The TF editor's points and selected point, and a point's place on the page (CSS px). */
    tfEditor: () => ({ points: editor.points, selected: editor.selected, density: tf.density_scale }),
    tfPointClient: (i: number) => editor.clientOf(i),
    /** The editor's colour strip as drawn, at `k` columns: the canvas's RGB and the TF's there. */
    tfStrip: (k: number) => {
      const c = $<HTMLCanvasElement>("tf");
      const ctx = c.getContext("2d")!;
      return Array.from({ length: k }, (_, j) => {
        const { x, y, s } = editor.stripAt(j / (k - 1));
        const d = ctx.getImageData(x, y, 1, 1).data;
        return { s, canvas: [d[0], d[1], d[2]], tf: editor.stripColour(s).map((v) => Math.round(v * 255)) };
      });
    },
    /** Mean and standard deviation (0..255) of the image as the screen shows it: each pixel's
     * grey level over the mode's background. */
    shownStats: () => {
      draw();
      const n = imgPx;
      const px = image.read();
      const bg = backgroundOf(state.mode) === "#fff" ? 255 : 0;
      let sum = 0;
      let sq = 0;
      for (let i = 0; i < n * n; i++) {
        const a = px[4 * i + 3] / 255;
        const v = (px[4 * i] + px[4 * i + 1] + px[4 * i + 2]) / 3 + bg * (1 - a);
        sum += v;
        sq += v * v;
      }
      const mean = sum / (n * n);
      return { mean, std: Math.sqrt(Math.max(0, sq / (n * n) - mean * mean)), hint: $("wflat").textContent, hash: location.hash };
    },
    readPixels: () => {
      return Array.from(image.read());
    },
  };
  // Embedded in a notebook (host.ts): a state the kernel's traits set, shown in place through the
  // page's own controls (another dataset starts the page again).
  onStateFromHost((hash) => {
    const s = decodeState(hash);
    if (s.dataset && s.dataset !== state.dataset) return reloadWith(hash);
    if (s.mode !== state.mode && MODES.includes(s.mode)) {
      modeSel.value = s.mode;
      modeSel.onchange!(new Event("change"));
    }
    if (s.tf === "custom" && s.points && JSON.stringify(s.points) !== JSON.stringify(state.points)) {
      const pts = s.points as TfPoint[]; // five numbers each (decodeState)
      editor.set(pts);
      tf = { ...tf, points: pts };
      state.points = pts;
      state.tf = "custom";
      presetSel.value = "custom";
      tfChanged();
    } else if (s.tf !== state.tf && presets.has(s.tf)) {
      presetSel.value = s.tf;
      presetSel.onchange!(new Event("change"));
    }
    if (s.density !== undefined && s.density !== state.density) {
      density.value = String(s.density);
      density.onchange!(new Event("change"));
    }
    if (s.zoom !== state.zoom || s.at[0] !== state.at[0] || s.at[1] !== state.at[1]) setView2d(s.zoom, s.at);
    if (Math.hypot(s.dir[0] - dir[0], s.dir[1] - dir[1], s.dir[2] - dir[2]) > 1e-9) goTo(s.dir);
  });
  applyTf();
  setView2d(zoom, at);
  goTo(dir);
}

start().catch(showError);
