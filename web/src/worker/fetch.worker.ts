// Fetch and decode view samples off the main thread. Requests are frozen objects that can be
// logged and replayed: {seq, storeUrl, manifest, viewId}; replies carry the decoded MM-PRI.
import { readMm, readOrtho3, readSplines, viewFiles, type Manifest } from "../api/store";
import { localDecoder, poolSize, useZstd, ZstdPool } from "./zstd";
import type { Splines } from "../api/splines";
import type { AxisPri } from "../renderers/ortho3";
import { useBridge } from "../host";

export interface FetchRequest {
  readonly seq: number;
  readonly storeUrl: string;
  readonly manifest: Manifest;
  readonly viewId: number;
  /** Also fetch the LS-PRI (spline modes). */
  readonly splines: boolean;
  /** Fetch the store's three orthogonal LS-PRIs instead of a view (viewId −1). */
  readonly ortho3?: boolean;
}
/** Give up request `cancel` (a prefetch whose link a newly wanted view needs): its fetches are
 * aborted and it replies `cancelled`. */
export interface CancelRequest {
  readonly cancel: number;
}
export type FetchReply =
  | { seq: number; viewId: number; progress: number }
  /** Progressive delivery: a view's MM-PRI as soon as it is decoded, ahead of its splines, then (store
   * format 4) the base layer of its splines, a coarse LS-PRI; the full reply follows. `bytes`: the
   * view's bytes fetched so far. */
  | { seq: number; viewId: number; ok: true; stage: "mm"; mm: Float32Array; n: number; bytes: number }
  | { seq: number; viewId: number; ok: true; stage: "base"; mm: Float32Array; n: number; bytes: number; splines: Splines }
  /** `ms`: the worker's time from the request to the decoded view; `fetchMs`: to the last file's arrival. */
  | { seq: number; viewId: number; ok: true; mm: Float32Array; n: number; bytes: number; splines?: Splines; ms: number; fetchMs: number }
  | { seq: number; viewId: number; ok: false; error: string; cancelled?: boolean }
  | { seq: number; viewId: -1; ok: true; ortho3: AxisPri[]; bytes: number };

// A view's zstd frames decode on a pool of workers, one per core (in this thread where a worker
// cannot start workers); the decoders load now, in parallel with the page's API calls.
const pool = poolSize() > 0 ? new ZstdPool(poolSize()) : null;
useZstd(pool);
const decoderReady = pool ? Promise.resolve() : localDecoder().then(() => undefined, () => undefined);
// The splines' decoder (a chunk of its own) loads now too, not when a view's first splines arrive.
import("../api/splines").catch(() => {}); // a failure is the first view's error
/** The requests under way, by seq: what a CancelRequest aborts. */
const running = new Map<number, AbortController>();
self.onmessage = async (e: MessageEvent<FetchRequest | CancelRequest | { bridge: MessagePort }>) => {
  // Embedded in a notebook (../host.ts): the port this worker's requests go through, first.
  if ("bridge" in e.data) return useBridge(e.data.bridge);
  if ("cancel" in e.data) return running.get(e.data.cancel)?.abort();
  const r = Object.freeze(e.data);
  const ctl = new AbortController();
  running.set(r.seq, ctl);
  const signal = ctl.signal;
  await decoderReady;
  const t0 = performance.now();
  let lastFile = t0;
  const progress = (b: number) => {
    lastFile = performance.now();
    (self as unknown as Worker).postMessage({ seq: r.seq, viewId: r.viewId, progress: b } satisfies FetchReply);
  };
  try {
    signal.throwIfAborted();
    if (r.ortho3) {
      const { axes, bytes } = await readOrtho3(r.storeUrl, r.manifest, progress);
      const reply: FetchReply = { seq: r.seq, viewId: -1, ok: true, ortho3: axes, bytes };
      (self as unknown as Worker).postMessage(reply, axes.flatMap((a) => [a.knots.buffer as ArrayBuffer, a.index.buffer as ArrayBuffer]));
      return;
    }
    // One reader for the view's files: with splines, their metadata comes beside the MM-PRI.
    const files = viewFiles(r.storeUrl, r.manifest, r.viewId, progress, r.splines, signal);
    const { mm, n, bytes } = await readMm(r.storeUrl, r.manifest, r.viewId, progress, files);
    const transfer: ArrayBuffer[] = [mm.buffer as ArrayBuffer];
    let splines: Splines | undefined;
    let total = bytes;
    if (r.splines) {
      // The MM-PRI first: the page draws it while the splines arrive.
      signal.throwIfAborted();
      const early = mm.slice();
      (self as unknown as Worker).postMessage({ seq: r.seq, viewId: r.viewId, ok: true, stage: "mm", mm: early, n, bytes } satisfies FetchReply, [early.buffer as ArrayBuffer]);
      const s = await readSplines(r.storeUrl, r.manifest, r.viewId, progress, (b, got) => {
        if (signal.aborted) return;
        const m2 = mm.slice();
        (self as unknown as Worker).postMessage({ seq: r.seq, viewId: r.viewId, ok: true, stage: "base", mm: m2, n, bytes: got, splines: b } satisfies FetchReply,
          [m2.buffer as ArrayBuffer, b.knots.buffer as ArrayBuffer, b.index.buffer as ArrayBuffer]);
      }, files);
      splines = s.splines;
      total = s.bytes;
      transfer.push(splines.knots.buffer as ArrayBuffer, splines.index.buffer as ArrayBuffer);
    }
    signal.throwIfAborted();
    const reply: FetchReply = { seq: r.seq, viewId: r.viewId, ok: true, mm, n, bytes: total, splines,
      ms: performance.now() - t0, fetchMs: lastFile - t0 };
    (self as unknown as Worker).postMessage(reply, transfer);
  } catch (err) {
    if (signal.aborted) {
      (self as unknown as Worker).postMessage({ seq: r.seq, viewId: r.viewId, ok: false, cancelled: true, error: `view ${r.viewId}: cancelled` } satisfies FetchReply);
      return;
    }
    // zarrita wraps codec errors; the cause says what is wrong (e.g. a failed checksum).
    const parts: string[] = [];
    for (let e: unknown = err; e; e = e instanceof Error ? e.cause : undefined) parts.push(e instanceof Error ? e.message : String(e));
    const msg = parts.join(": ");
    (self as unknown as Worker).postMessage({ seq: r.seq, viewId: r.viewId, ok: false, error: `view ${r.viewId}: ${msg}` } satisfies FetchReply);
  } finally {
    running.delete(r.seq);
  }
};
