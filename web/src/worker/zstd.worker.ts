// One decoder of the zstd pool (zstd.ts `ZstdPool`): frames in, their bytes out (transferred).
import { decodeFrame, localDecoder, type ZstdReply, type ZstdRequest } from "./zstd";

// Instantiate the decoder now, before the first frame arrives.
void localDecoder().catch(() => undefined);

self.onmessage = async (e: MessageEvent<ZstdRequest>) => {
  const { id, frame, size } = e.data;
  const post = (self as unknown as Worker).postMessage.bind(self);
  try {
    const out = decodeFrame(await localDecoder(), frame, size);
    post({ id, ok: true, out } satisfies ZstdReply, [out.buffer as ArrayBuffer]);
  } catch (err) {
    post({ id, ok: false, error: err instanceof Error ? err.message : String(err) } satisfies ZstdReply);
  }
};
