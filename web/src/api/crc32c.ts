// A crc32c codec that checks: zarrita's built-in one strips the 4 checksum bytes without
// comparing them, so a corrupt chunk would decode to wrong data. Every store chunk (and every
// shard index) carries crc32c (docs/store-format.md); a mismatch is an error the page shows.
import * as zarr from "zarrita";

// Slice-by-8 tables: TABLE[t · 256 + b] is the CRC of byte b followed by t zero bytes, so eight
// bytes fold into the CRC with eight lookups and no per-byte dependency chain.
const TABLE = (() => {
  const t = new Uint32Array(8 * 256);
  for (let i = 0; i < 256; i++) {
    let c = i;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0x82f63b78 ^ (c >>> 1) : c >>> 1;
    t[i] = c >>> 0;
  }
  for (let s = 1; s < 8; s++)
    for (let i = 0; i < 256; i++) {
      const prev = t[(s - 1) * 256 + i];
      t[s * 256 + i] = (prev >>> 8) ^ t[prev & 0xff];
    }
  return t;
})();

export function crc32c(b: Uint8Array): number {
  const n = b.length;
  const end = n - (n & 7);
  let c = 0xffffffff;
  let i = 0;
  for (; i < end; i += 8) {
    const lo = (b[i] | (b[i + 1] << 8) | (b[i + 2] << 16) | (b[i + 3] << 24)) ^ c;
    c = TABLE[1792 + (lo & 0xff)] ^ TABLE[1536 + ((lo >>> 8) & 0xff)] ^ TABLE[1280 + ((lo >>> 16) & 0xff)] ^ TABLE[1024 + (lo >>> 24)] ^
      TABLE[768 + b[i + 4]] ^ TABLE[512 + b[i + 5]] ^ TABLE[256 + b[i + 6]] ^ TABLE[b[i + 7]];
  }
  for (; i < n; i++) c = TABLE[(c ^ b[i]) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

export class ChecksumError extends Error {}

class CheckedCrc32c {
  kind = "bytes_to_bytes" as const;
  static fromConfig() {
    return new CheckedCrc32c();
  }
  encode(): never {
    throw new Error("pixelray's client only reads stores");
  }
  decode(arr: Uint8Array): Uint8Array {
    const n = arr.byteLength - 4;
    if (n < 0) throw new ChecksumError("a chunk is shorter than its checksum: the store is corrupt");
    const body = new Uint8Array(arr.buffer, arr.byteOffset, n);
    const want = new DataView(arr.buffer, arr.byteOffset + n, 4).getUint32(0, true);
    if (crc32c(body) !== want) throw new ChecksumError("a chunk fails its crc32c checksum: the store is corrupt (rebuild the view)");
    return body;
  }
  computeEncodedSize(decodedSize: number) {
    return decodedSize + 4;
  }
}

export function useCheckedCrc32c(): void {
  zarr.registry.set("crc32c", async () => CheckedCrc32c as never);
}
