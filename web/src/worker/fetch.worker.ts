// Fetch and decode view samples off the main thread. Requests are frozen objects that can be
// logged and replayed: {seq, storeUrl, manifest, viewId}; replies carry the decoded MM-PRI.
import { readMm, type Manifest } from "../api/store";

export interface FetchRequest {
  readonly seq: number;
  readonly storeUrl: string;
  readonly manifest: Manifest;
  readonly viewId: number;
}
export type FetchReply =
  | { seq: number; viewId: number; ok: true; mm: Float32Array; n: number; bytes: number }
  | { seq: number; viewId: number; ok: false; error: string };

self.onmessage = async (e: MessageEvent<FetchRequest>) => {
  const r = Object.freeze(e.data);
  try {
    const { mm, n, bytes } = await readMm(r.storeUrl, r.manifest, r.viewId);
    const reply: FetchReply = { seq: r.seq, viewId: r.viewId, ok: true, mm, n, bytes };
    (self as unknown as Worker).postMessage(reply, [mm.buffer]);
  } catch (err) {
    const msg = err instanceof Error ? err.message : String(err);
    (self as unknown as Worker).postMessage({ seq: r.seq, viewId: r.viewId, ok: false, error: `view ${r.viewId}: ${msg}` } satisfies FetchReply);
  }
};
