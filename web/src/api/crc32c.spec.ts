import { describe, expect, it } from "vitest";
import { crc32c } from "./crc32c";

// The definition, one bit at a time (reflected Castagnoli polynomial).
function bitwise(b: Uint8Array): number {
  let c = 0xffffffff;
  for (const x of b) {
    c ^= x;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0x82f63b78 ^ (c >>> 1) : c >>> 1;
  }
  return (c ^ 0xffffffff) >>> 0;
}

describe("crc32c", () => {
  it("matches the standard check value", () => {
    expect(crc32c(new TextEncoder().encode("123456789"))).toBe(0xe3069283);
    expect(crc32c(new Uint8Array(32))).toBe(0x8a9136aa);
  });
  it("matches the bitwise definition at every length and offset of eight-byte steps", () => {
    const data = new Uint8Array(300).map((_, i) => (i * 2654435761) >>> 24);
    for (let n = 0; n <= 41; n++) for (const off of [0, 1, 3]) expect(crc32c(data.subarray(off, off + n))).toBe(bitwise(data.subarray(off, off + n)));
    expect(crc32c(data)).toBe(bitwise(data));
  });
});
