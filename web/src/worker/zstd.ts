// The zstd codec of the client's store reads (docs/store-format.md: every inner chunk is
// bytes → zstd → crc32c). Frames are decoded by zstddec's WebAssembly build of libzstd, on a
// pool of decoder workers so that a view's chunks decode on every core (`ZstdPool`), or in the
// calling thread where a worker cannot start one.
import * as zarr from "zarrita";
import type { ZSTDDecoder } from "zstddec";

/** A frame that does not decode to exactly its chunk's bytes: the store is damaged. */
export class FrameError extends Error {}

const BYTES_PER: Record<string, number> = {
  int8: 1, uint8: 1, bool: 1, int16: 2, uint16: 2, float16: 2, int32: 4, uint32: 4, float32: 4, int64: 8, uint64: 8, float64: 8,
};

/** Decoded bytes of one chunk of this shape and data type (zarr v3 chunks always hold the whole chunk shape). */
export function chunkBytes(shape: readonly number[], dataType: string): number {
  const b = BYTES_PER[dataType];
  if (!b) throw new FrameError(`the zstd codec cannot size a chunk of data type ${dataType}`);
  return shape.reduce((a, d) => a * d, b);
}

let decoder: Promise<ZSTDDecoder> | undefined;
/** This thread's decoder (the wasm module is instantiated once per thread). */
export function localDecoder(): Promise<ZSTDDecoder> {
  decoder ??= (async () => {
    const { ZSTDDecoder } = await import("zstddec");
    const d = new ZSTDDecoder();
    await d.init();
    return d;
  })();
  return decoder;
}

/** Decode one frame that must hold exactly `size` bytes. zstddec returns libzstd's result
 * unchecked, so a short, corrupt or oversized frame is caught here by its length. */
export function decodeFrame(d: ZSTDDecoder, frame: Uint8Array, size: number): Uint8Array {
  let out: Uint8Array;
  try {
    out = d.decode(frame, size);
  } catch (err) {
    throw new FrameError(`a chunk's zstd frame does not decode (${err instanceof Error ? err.message : String(err)}): the store is corrupt`);
  }
  if (out.byteLength !== size) throw new FrameError(`a chunk's zstd frame does not decode to its ${size} bytes: the store is corrupt`);
  return out;
}

interface Job {
  resolve: (b: Uint8Array) => void;
  reject: (e: Error) => void;
}
export interface ZstdRequest {
  id: number;
  frame: Uint8Array;
  size: number;
}
export type ZstdReply = { id: number; ok: true; out: Uint8Array } | { id: number; ok: false; error: string };

/** Decoder workers; each frame goes to the one with the fewest frames pending. */
export class ZstdPool {
  private readonly workers: Worker[] = [];
  private readonly pending: number[] = [];
  private readonly jobs = new Map<number, Job>();
  private next = 0;

  constructor(size: number) {
    for (let i = 0; i < size; i++) {
      const w = new Worker(new URL("./zstd.worker.ts", import.meta.url), { type: "module" });
      const slot = i;
      w.onmessage = (e: MessageEvent<ZstdReply>) => {
        const r = e.data;
        const job = this.jobs.get(r.id);
        if (!job) return;
        this.jobs.delete(r.id);
        this.pending[slot]--;
        if (r.ok) job.resolve(r.out);
        else job.reject(new FrameError(r.error));
      };
      this.workers.push(w);
      this.pending.push(0);
    }
  }

  get size(): number {
    return this.workers.length;
  }

  decode(frame: Uint8Array, size: number): Promise<Uint8Array> {
    let slot = 0;
    for (let i = 1; i < this.pending.length; i++) if (this.pending[i] < this.pending[slot]) slot = i;
    const id = this.next++;
    // The frame is a view into a whole shard file: copy it into its own buffer to hand it over.
    const own = frame.slice();
    this.pending[slot]++;
    return new Promise<Uint8Array>((resolve, reject) => {
      this.jobs.set(id, { resolve, reject });
      this.workers[slot].postMessage({ id, frame: own, size } satisfies ZstdRequest, [own.buffer]);
    });
  }

  terminate(): void {
    for (const w of this.workers) w.terminate();
    for (const j of this.jobs.values()) j.reject(new FrameError("the zstd decoder pool was stopped"));
    this.jobs.clear();
  }
}

/** Workers for a pool in this thread: one per core, at most four (none where workers cannot start). */
export function poolSize(): number {
  // The notebook's single-file client (vite.widget.config.ts) has no decoder worker's file to start.
  if (typeof Worker === "undefined" || import.meta.env.MODE === "embed") return 0;
  const cores = (globalThis.navigator as Navigator | undefined)?.hardwareConcurrency ?? 2;
  return Math.max(1, Math.min(4, cores));
}

/** Register zarrita's "zstd" codec: frames decode on `pool`, or in this thread without one. */
export function useZstd(pool: ZstdPool | null): void {
  class Zstd {
    readonly kind = "bytes_to_bytes" as const;
    constructor(private readonly size: number) {}
    static fromConfig(_config: unknown, meta: { shape: number[]; dataType: string }) {
      return new Zstd(chunkBytes(meta.shape, meta.dataType));
    }
    encode(): never {
      throw new Error("pixelray's client only reads stores");
    }
    async decode(frame: Uint8Array): Promise<Uint8Array> {
      if (pool) return pool.decode(frame, this.size);
      return decodeFrame(await localDecoder(), frame, this.size);
    }
  }
  zarr.registry.set("zstd", async () => Zstd as never);
}
