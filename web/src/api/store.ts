// The server's JSON API and the store, read with zarrita (docs/store-format.md).
import * as zarr from "zarrita";
import { crc32c, useCheckedCrc32c } from "./crc32c";
import { baseUrl, transportFetch } from "../host";

useCheckedCrc32c();

export interface ViewEntry {
  id: number;
  level: number;
  direction: [number, number, number];
  up: [number, number, number];
  /** Format 3: the view has no group; it is this view seen from the other side (pri::antipode_ls). */
  antipode_of?: number;
  /** A closer sample of a region of the view (on demand): pixels x0 .., rows y0 .. of the view at
   * full_px pixels (docs/server.md). Not a view of the whole volume. */
  window?: [number, number, number];
}

export interface Manifest {
  format: string;
  format_version: number;
  status: string;
  volume: {
    source: string; dims: number[]; spacing: number[]; dtype: string; value_range: number[]; histogram?: number[];
    /** The voxel axes x, y, z as unit patient directions (LPS), where the source records them. */
    orientation?: { space: "LPS"; axes: [number, number, number][] };
  };
  build: { image_px: number; tile_px: number; level: number; epsilon: number; sampling: string; ortho3?: boolean };
  quantisation: { scalar_bits: number; scalar_scale: number; scalar_offset: number };
  views: ViewEntry[];
  /** On-demand view samples (`pixelray serve --volume`): whether the server computes them, and those written so far. */
  ondemand?: { enabled: boolean; views: ViewEntry[] };
}

export interface Dataset {
  name: string;
  url: string;
  status: string;
  views: number;
  image_px: number;
}

export class ApiError extends Error {}

/** A store file that fails its group's manifest (a damaged store on the server). */
export class DamagedStoreError extends Error {}

async function getJson<T>(url: string): Promise<T> {
  let r: Response;
  try {
    r = await transportFetch(url);
  } catch {
    throw new ApiError(`The server does not answer (${url}). Is pixelray serve running?`);
  }
  if (!r.ok) throw new ApiError(`${url}: the server answered ${r.status} ${r.statusText}.`);
  return (await r.json()) as T;
}

/** The API answers the server put into the page (its `pixelray-boot` element: the list of
 * datasets and the first one's manifest, server/app.py `boot_script`), each taken once; none
 * in a worker, a notebook's viewer or a page the server did not write. */
let boot: { datasets?: Dataset[]; manifests?: Record<string, Manifest> } | undefined;
function booted() {
  if (boot) return boot;
  boot = {};
  const el = typeof document === "undefined" ? null : document.getElementById("pixelray-boot");
  try {
    if (el?.textContent) boot = JSON.parse(el.textContent) as typeof boot;
  } catch {
    // not JSON: the page asks the API instead
  }
  return boot!;
}

export function datasets(): Promise<Dataset[]> {
  const b = booted();
  const list = b.datasets;
  b.datasets = undefined;
  return Array.isArray(list) ? Promise.resolve(list) : getJson<Dataset[]>("/api/datasets");
}
export function manifest(name: string): Promise<Manifest> {
  const b = booted();
  const m = b.manifests && Object.hasOwn(b.manifests, name) ? b.manifests[name] : undefined;
  if (m) delete b.manifests![name];
  return m ? Promise.resolve(m) : getJson<Manifest>(`/api/datasets/${encodeURIComponent(name)}`);
}
export const presets = () => getJson<Record<string, unknown>>("/api/presets");

export function viewKey(id: number): string {
  return String(id).padStart(6, "0");
}

/** On-demand view ids start here (store/format.py ONDEMAND_BASE). */
export const ONDEMAND_BASE = 1_000_000;

/** A view's group in its store: views/NNNNNN, or ondemand/NNNNNN for an on-demand one. */
export function viewPath(id: number): string {
  return id >= ONDEMAND_BASE ? `ondemand/${viewKey(id - ONDEMAND_BASE)}` : `views/${viewKey(id)}`;
}

/** The group that holds a view's data: its own, or for a derived antipode (format 3) the
 * group of the view it is derived from. */
export function storedView(m: Manifest, id: number): { id: number; antipode: boolean } {
  const v = m.views.find((e) => e.id === id);
  return v?.antipode_of != null ? { id: v.antipode_of, antipode: true } : { id, antipode: false };
}

/** The bounding-sphere diameter of a store's views (geom/camera.rs `depth`). */
export function diameterOf(m: Manifest): number {
  return Math.hypot(...m.volume.dims.map((d, i) => (d - 1) * m.volume.spacing[i]));
}

/** The state of an on-demand view request (server/ondemand.py `Job.public`). */
export interface ViewJob {
  job: number;
  status: "queued" | "running" | "done" | "dropped" | "failed";
  position?: number;
  view?: ViewEntry;
  error?: string;
}

async function jobReply(r: Response, url: string): Promise<ViewJob> {
  if (!r.ok) {
    let msg = `${r.status} ${r.statusText}`;
    try {
      msg = ((await r.json()) as { error?: string }).error ?? msg;
    } catch {
      // not JSON: the status line says it
    }
    throw new ApiError(`${url}: ${msg}`);
  }
  return (await r.json()) as ViewJob;
}

/** Ask the server for a view sample at `direction` (computed on demand); with `window`
 * [full_px, x0, y0], a closer sample of that region of the view. */
export async function requestView(name: string, direction: number[], up: number[], client: string, window?: [number, number, number]): Promise<ViewJob> {
  const url = `/api/datasets/${encodeURIComponent(name)}/views`;
  const body = JSON.stringify(window ? { direction, up, client, window } : { direction, up, client });
  const r = await transportFetch(url, { method: "POST", headers: { "Content-Type": "application/json" }, body });
  return jobReply(r, url);
}

export async function viewJob(name: string, job: number): Promise<ViewJob> {
  const url = `/api/datasets/${encodeURIComponent(name)}/views/${job}`;
  return jobReply(await transportFetch(url, { cache: "no-store" }), url);
}

export interface Quant {
  t_quantum: number;
}

/** Arrays of one view group, counting the bytes fetched. A shard file is fetched whole, once,
 * and its index and chunks are served from memory: a view's shard holds everything the client
 * renders, and one request per shard beats one per inner chunk on a high-latency link. */
/** `onProgress` gets the bytes fetched so far after each file (the page's loading indicator).
 * `group` (a view's group, or `ortho3`): every file under it is checked against the group's
 * manifest (its `zarr.json` attribute `files`, store/manifest.py): a listed file that is
 * missing or of another size, an array's metadata that was changed, or a file the build did
 * not write is an error, never read as fill value. */
function viewReader(storeUrl: string, onProgress: (bytes: number) => void = () => {}, group?: string, signal?: AbortSignal) {
  const counter = { bytes: 0 };
  const base = new zarr.FetchStore(new URL(storeUrl, baseUrl()).href, { fetch: transportFetch });
  const whole = new Map<string, Promise<Uint8Array | undefined>>();
  const fetched = (key: zarr.AbsolutePath) => base.get(key, signal ? { signal } : undefined).then((v) => {
    counter.bytes += v?.byteLength ?? 0;
    onProgress(counter.bytes);
    return v;
  });
  const listing = group === undefined ? undefined : fetched(`/${group}/zarr.json`).then((v) => {
    if (!v) throw new DamagedStoreError(`${group}: its metadata is missing: the store is damaged (run pixelray verify)`);
    const attrs = JSON.parse(new TextDecoder().decode(v)).attributes ?? {};
    const g = /^(views|ondemand)\/(\d+)$/.exec(group!);
    if (g) {
      const id = Number(g[2]) + (g[1] === "ondemand" ? ONDEMAND_BASE : 0);
      if (attrs.view_id !== id) throw new DamagedStoreError(`${group} holds the data of view ${attrs.view_id}, not of view ${id}: the store is damaged (run pixelray verify)`);
    }
    return (attrs.files ?? null) as Record<string, [number, string]> | null;
  });
  // A fetch of the view's files that fails the check above rejects; nothing awaits the listing alone.
  listing?.catch(() => {});
  const checked = async (key: zarr.AbsolutePath, v: Uint8Array | undefined) => {
    const files = listing && key.startsWith(`/${group}/`) ? await listing : null;
    if (!files) return v;
    const rel = key.slice(group!.length + 2);
    const want = files[rel];
    if (!want) {
      if (v) throw new DamagedStoreError(`${group}/${rel}: a file the build did not write: the store is damaged (run pixelray verify)`);
      return v; // a chunk of fill value only, which is not stored
    }
    if (!v) throw new DamagedStoreError(`${group}/${rel} is missing: the store is damaged (run pixelray verify)`);
    if (v.byteLength !== want[0]) throw new DamagedStoreError(`${group}/${rel} holds ${v.byteLength} bytes, not the ${want[0]} written: the store is damaged`);
    if (rel.endsWith("zarr.json") && (crc32c(v) >>> 0).toString(16).padStart(8, "0") !== want[1])
      throw new DamagedStoreError(`${group}/${rel} was changed: the store is damaged (run pixelray verify)`);
    return v;
  };
  const file = (key: zarr.AbsolutePath) => {
    let p = whole.get(key);
    if (!p) {
      p = fetched(key).then((v) => checked(key, v));
      whole.set(key, p);
    }
    return p;
  };
  const store: zarr.Readable = {
    async get(key) {
      return file(key);
    },
    async getRange(key, range) {
      const v = await file(key);
      if (!v) return undefined;
      if ("suffixLength" in range) return v.subarray(Math.max(0, v.byteLength - range.suffixLength));
      return v.subarray(range.offset, range.offset + range.length);
    },
  };
  const root = zarr.root(store);
  const open = (path: string) => zarr.open.v3(root.resolve(path), { kind: "array" });
  const read = async (path: string) => {
    const arr = await open(path);
    return { arr, chunk: await zarr.get(arr) };
  };
  /** Fetch files ahead (store keys such as `/views/000000/ls_t/c/0`); a later read takes them
   * from memory. Resolves once they are in (never rejects: a read of the key gets the error). */
  const prefetch = (keys: string[]) => Promise.all(keys.map((k) => file(k as zarr.AbsolutePath).catch(() => {}))).then(() => {});
  return { counter, read, open, prefetch };
}
type ViewReader = ReturnType<typeof viewReader>;

/** The files of one view's group, fetched once each and shared by `readMm` and `readSplines`
 * (the group's manifest is fetched once). The MM-PRI's files are asked for at once, beside the
 * group's manifest, and with `splines` the metadata of the LS-PRI's base layer and its counts
 * too: small files whose round trips would otherwise come one after another. The keys are the
 * ones pixelray writes (one shard per array); a store laid out otherwise reads its files when
 * they are wanted. `signal` aborts its fetches. */
export function viewFiles(storeUrl: string, m: Manifest, id: number, onProgress?: (bytes: number) => void, splines = false,
                          signal?: AbortSignal): ViewReader {
  const key = viewPath(storedView(m, id).id);
  const r = viewReader(storeUrl, onProgress, key, signal);
  const mm = r.prefetch([`/${key}/mm/zarr.json`, `/${key}/mm/c/0/0/0`]);
  if (splines) {
    void r.prefetch([...layerArrays(m).map((a) => `/${key}/ls_${a}/zarr.json`), `/${key}/ls_counts/c/0/0`]);
    // The (base layer's) knots once the MM-PRI is in, not once their metadata is read: a round
    // trip less before the largest files, which would only share the MM-PRI's bandwidth before.
    void mm.then(() => r.prefetch(layerArrays(m).filter((a) => a !== "counts").map((a) => `/${key}/ls_${a}/c/0`)));
  }
  return r;
}

/** A knot list's arrays (`ls_counts`, …): format 5 holds the depth codes that do not fit a byte in `_t_wide`. */
const layerArrays = (m: Manifest) => ["counts", "t", "s", ...(m.format_version >= 5 ? ["t_wide"] : [])];

/** A view's LS-PRI decoded into the knot + index layout (`bytes`: what `files` fetched in all). The knot arrays are read an inner
 * chunk at a time, each chunk's knots decoded as soon as it is decompressed (the frames
 * decompress on the zstd pool meanwhile). A format-4 store holds it in two layers
 * (docs/store-format.md, "Layers"): the base layer (`ls_*`) is read first and handed to
 * `onBase` (a coarse LS-PRI a page can draw at once), then the refinement (`ls_refine_*`),
 * and the splines are the two merged. */
export async function readSplines(storeUrl: string, m: Manifest, id: number, onProgress?: (bytes: number) => void,
                                  onBase?: (base: import("./splines").Splines, bytes: number) => void,
                                  files: ViewReader = viewFiles(storeUrl, m, id, onProgress, true)): Promise<{ splines: import("./splines").Splines; bytes: number }> {
  const { KnotStream, tileOrder, antipodeSplines, mergeLayers } = await import("./splines");
  const stored = storedView(m, id);
  const key = viewPath(stored.id);
  const { counter, read, open, prefetch } = files;
  const q = m.quantisation as unknown as { t_quantum: number; scalar_scale: number };
  let order: Uint32Array | undefined;
  /** One layer's splines; `fetched` runs once its knot arrays' files are all in (their first chunks decoded). */
  const layer = async (prefix: string, fetched?: () => void) => {
    // Format 5: the depth codes that do not fit a byte (a small array, read whole beside the knot chunks).
    const wide = m.format_version >= 5 ? read(`${key}/${prefix}_t_wide`) : undefined;
    wide?.catch(() => {}); // awaited below
    const [c, t, s] = await Promise.all([read(`${key}/${prefix}_counts`), open(`${key}/${prefix}_t`), open(`${key}/${prefix}_s`)]);
    const n = c.arr.shape[0];
    const total = t.shape[0];
    if (s.shape[0] !== total) throw new Error(`${key}: ${prefix}_t holds ${total} knots but ${prefix}_s ${s.shape[0]}: the store is corrupt`);
    order ??= tileOrder(n, m.build.tile_px);
    const ks = new KnotStream(order, c.chunk.data as ArrayLike<number>, total, q.t_quantum, q.scalar_scale);
    const chunks = (a: zarr.Array<zarr.DataType, zarr.Readable>) => Array.from({ length: Math.ceil(total / a.chunks[0]) }, (_, j) => ({
      k0: j * a.chunks[0], data: a.getChunk([j]).then((ch) => ch.data as ArrayLike<number>) }));
    const [sc, tc] = [chunks(s), chunks(t)];
    // A shard file is fetched whole before its first chunk decodes.
    if (fetched) void Promise.all([sc[0]?.data, tc[0]?.data, wide]).then(fetched, () => {});
    const scalars = sc.map(({ k0, data }) => data.then((d) => ks.scalars(k0, d)));
    let depths = wide ? wide.then((w) => ks.setWide(w.chunk.data as ArrayLike<number>)) : Promise.resolve();
    for (const { k0, data } of tc) depths = Promise.all([data, depths]).then(([d]) => ks.depths(k0, d));
    await Promise.all([...scalars, depths]);
    return { n, knots: ks.knots, index: ks.index };
  };
  const seen = (s: import("./splines").Splines, copy: boolean) => {
    if (!stored.antipode) return copy ? { n: s.n, knots: s.knots.slice(), index: s.index.slice() } : s;
    return antipodeSplines(copy ? { n: s.n, knots: s.knots.slice(), index: s.index } : s, diameterOf(m));
  };
  // Format 4: once the base layer's bytes are in, the refinement's files are fetched while the base
  // decodes (not before: on a slow link they would share its bandwidth). The keys are the ones
  // pixelray writes (one shard per array); a store laid out otherwise reads them when they are wanted.
  const layered = m.format_version >= 4;
  const ahead = () => prefetch(layerArrays(m).flatMap((a) => [`/${key}/ls_refine_${a}/zarr.json`, `/${key}/ls_refine_${a}/c/0${a === "counts" ? "/0" : ""}`]));
  const base = await layer("ls", layered ? ahead : undefined);
  if (!layered) return { splines: seen(base, false), bytes: counter.bytes };
  onBase?.(seen(base, true), counter.bytes);
  const refine = await layer("ls_refine");
  return { splines: seen(mergeLayers(order!, base, refine), false), bytes: counter.bytes };
}

/** A view's MM-PRI decoded to (min, max) float pairs, row-major, row 0 at the top; a ray that
 * misses becomes (1, 0) so min > max. `bytes`: what `files` fetched by then. */
export async function readMm(storeUrl: string, m: Manifest, id: number, onProgress?: (bytes: number) => void,
                             files: ViewReader = viewFiles(storeUrl, m, id, onProgress)): Promise<{ mm: Float32Array; n: number; bytes: number }> {
  const stored = storedView(m, id);
  const { counter, read } = files;
  const { arr, chunk } = await read(`${viewPath(stored.id)}/mm`);
  const bytes = counter.bytes;
  const codes = chunk.data as Uint8Array | Uint16Array;
  const n = arr.shape[0];
  const scale = m.quantisation.scalar_scale;
  const off = m.quantisation.scalar_offset;
  const mm = new Float32Array(n * n * 2);
  for (let p = 0; p < n * n; p++) {
    const lo = codes[2 * p];
    const hi = codes[2 * p + 1];
    if (lo > hi) {
      mm[2 * p] = 1;
      mm[2 * p + 1] = 0;
    } else {
      mm[2 * p] = Math.fround(Math.fround(lo) * Math.fround(scale)) + off;
      mm[2 * p + 1] = Math.fround(Math.fround(hi) * Math.fround(scale)) + off;
    }
  }
  if (stored.antipode) {
    const { antipodeMm } = await import("./splines");
    return { mm: antipodeMm(mm, n), n, bytes };
  }
  return { mm, n, bytes };
}

/** The three orthogonal LS-PRIs of a store built with --ortho3 (docs/store-format.md, group ortho3/). */
export async function readOrtho3(storeUrl: string, m: Manifest, onProgress?: (bytes: number) => void): Promise<{ axes: import("../renderers/ortho3").AxisPri[]; bytes: number }> {
  const { decodeAxis, planeAxes } = await import("../renderers/ortho3");
  const { counter, read } = viewReader(storeUrl, onProgress, "ortho3");
  const scale = m.quantisation.scalar_scale;
  const axes = await Promise.all(["x", "y", "z"].map(async (name, a) => {
    const [c, t, s] = await Promise.all([read(`ortho3/${name}/counts`), read(`ortho3/${name}/t`), read(`ortho3/${name}/s`)]);
    const [ua, va] = planeAxes(a);
    const rows = m.volume.dims[va];
    const cols = m.volume.dims[ua];
    if (c.arr.shape[0] !== rows || c.arr.shape[1] !== cols) throw new Error(`ortho3/${name}: counts are ${c.arr.shape.join(" × ")}, expected ${rows} × ${cols}`);
    return decodeAxis(a, rows, cols, c.chunk.data as ArrayLike<number>, t.chunk.data as ArrayLike<number>, s.chunk.data as ArrayLike<number>, m.volume.spacing[a], scale);
  }));
  return { axes, bytes: counter.bytes };
}
