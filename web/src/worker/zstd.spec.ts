import { describe, expect, it } from "vitest";
import Zstd from "numcodecs/zstd";
import { chunkBytes, decodeFrame, FrameError, localDecoder } from "./zstd";

// Frames as the store writes them (numcodecs' zstd, level 1, the content size in the header).
async function frame(bytes: Uint8Array): Promise<Uint8Array> {
  return new Uint8Array(await Zstd.fromConfig({ id: "zstd", level: 1 }).encode(bytes));
}

describe("the client's zstd codec (zstddec, sizes from the chunk's metadata)", () => {
  it("sizes a chunk from its shape and data type", () => {
    expect(chunkBytes([131072], "uint16")).toBe(262144);
    expect(chunkBytes([64, 64, 2], "uint8")).toBe(8192);
    expect(chunkBytes([4, 5], "float32")).toBe(80);
    expect(() => chunkBytes([4], "string")).toThrow(FrameError);
  });

  it("decodes a stored frame to exactly its bytes", async () => {
    const raw = new Uint8Array(200003).map((_, i) => (i * 7919) % 251 ^ (i >> 9));
    const d = await localDecoder();
    expect(Array.from(decodeFrame(d, await frame(raw), raw.length))).toEqual(Array.from(raw));
  });

  it("refuses a frame that is corrupt, cut short, or not of the chunk's size", async () => {
    const raw = new Uint8Array(65536).map((_, i) => (i * 31) & 0xff);
    const good = await frame(raw);
    const d = await localDecoder();
    expect(() => decodeFrame(d, good, raw.length - 1)).toThrow(FrameError); // larger than its chunk
    expect(() => decodeFrame(d, good, raw.length + 1)).toThrow(FrameError); // smaller than its chunk
    expect(() => decodeFrame(d, good.subarray(0, good.length - 3), raw.length)).toThrow(FrameError);
    const garbage = good.slice();
    garbage.fill(0x5a, 0, 4); // the magic number gone
    expect(() => decodeFrame(d, garbage, raw.length)).toThrow(/corrupt/);
    // The decoder is still sound after the failures.
    expect(decodeFrame(d, good, raw.length).byteLength).toBe(raw.length);
  });
});
