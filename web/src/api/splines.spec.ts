import { describe, expect, it } from "vitest";
import { antipodeMm, antipodeSplines, decodeKnots, ESCAPE, KnotStream, medianSegmentLength, mergeLayers, select, splinesFrom, tileOrder } from "./splines";

describe("knot decoding (mirror of the core's decode: t delta codes × quantum, s codes × scale in f32)", () => {
  it("gives every knot's f32 depth and scalar, pixels in storage order", () => {
    const n = 5;
    const order = tileOrder(n, 2);
    const counts = new Uint16Array(n * n).map((_, p) => (p * 7) % 4);
    const total = counts.reduce((a, c) => a + c, 0);
    const t = new Uint16Array(total).map((_, k) => (k * 37) % 300 + 1);
    const s = new Uint16Array(total).map((_, k) => (k * 40503) & 0xffff);
    s[0] = 0xffff;
    const quantum = 0.0123456789;
    const scale = 1 / 65535.7;
    const { knots, index } = decodeKnots(order, counts, t, s, quantum, scale);
    let k = 0;
    for (const p of order) {
      expect(index[2 * p]).toBe(k);
      expect(index[2 * p + 1]).toBe(counts[p]);
      let code = 0;
      for (let j = 0; j < counts[p]; j++, k++) {
        code = j === 0 ? t[k] : code + t[k];
        expect(knots[2 * k]).toBe(Math.fround(code * quantum));
        expect(knots[2 * k + 1]).toBe(Math.fround(Math.fround(s[k]) * Math.fround(scale)));
      }
    }
    expect(k).toBe(total);
  });

  it("decodes the same a chunk at a time: scalars in any order, depths across chunk ends and empty pixels", () => {
    const n = 7;
    const order = tileOrder(n, 4);
    const counts = new Uint16Array(n * n).map((_, p) => (p % 5 === 0 ? 0 : (p * 13) % 9));
    const total = counts.reduce((a, c) => a + c, 0);
    const t = new Uint16Array(total).map((_, k) => (k * 101) % 700);
    const s = new Uint8Array(total).map((_, k) => (k * 53) & 0xff);
    const whole = decodeKnots(order, counts, t, s, 0.37, 1 / 255);
    for (const chunk of [1, 3, 8, 64, total + 5]) {
      const ks = new KnotStream(order, counts, total, 0.37, 1 / 255);
      const starts = Array.from({ length: Math.ceil(total / chunk) }, (_, j) => j * chunk);
      // The zarr chunk is padded past the last knot.
      const piece = (a: ArrayLike<number>, k0: number) => Array.from({ length: chunk }, (_, i) => (k0 + i < total ? a[k0 + i] : 999));
      for (const k0 of [...starts].reverse()) ks.scalars(k0, piece(s, k0));
      for (const k0 of starts) ks.depths(k0, piece(t, k0));
      expect(Array.from(ks.knots)).toEqual(Array.from(whole.knots));
      expect(Array.from(ks.index)).toEqual(Array.from(whole.index));
    }
  });

  it("format 5: a byte per depth code, ESCAPE standing for the next code stored whole, a chunk at a time", () => {
    const n = 7;
    const order = tileOrder(n, 4);
    const counts = new Uint16Array(n * n).map((_, p) => (p % 5 === 0 ? 0 : (p * 13) % 9));
    const total = counts.reduce((a, c) => a + c, 0);
    // Codes of 255 itself and above are stored whole (store/format.py split_depths).
    const t = new Uint32Array(total).map((_, k) => (k % 11 === 0 ? 255 + ((k * 7919) % 70000) : (k * 101) % 255));
    const s = new Uint8Array(total).map((_, k) => (k * 53) & 0xff);
    const narrow = Uint8Array.from(t, (c) => Math.min(c, ESCAPE));
    const wide = t.filter((c) => c >= ESCAPE);
    expect(wide.length).toBeGreaterThan(5);
    const whole = decodeKnots(order, counts, t, s, 0.37, 1 / 255);
    expect(Array.from(decodeKnots(order, counts, narrow, s, 0.37, 1 / 255, wide).knots)).toEqual(Array.from(whole.knots));
    for (const chunk of [1, 3, 64]) {
      // The whole codes given at construction, or later (readSplines: they arrive beside the chunks).
      const ks = new KnotStream(order, counts, total, 0.37, 1 / 255, chunk === 1 ? wide : undefined);
      if (chunk !== 1) ks.setWide(wide);
      for (let k0 = 0; k0 < total; k0 += chunk) ks.depths(k0, narrow.subarray(k0, k0 + chunk));
      for (let k = 0; k < total; k++) expect(ks.knots[2 * k]).toBe(whole.knots[2 * k]);
    }
    const late = new KnotStream(order, counts, total, 0.37, 1 / 255);
    late.depths(0, narrow.subarray(0, 3));
    expect(() => late.setWide(wide)).toThrow(/after the first depth codes/);
    // Arrays that disagree are a corrupt store, not other depths.
    expect(() => decodeKnots(order, counts, narrow, s, 0.37, 1 / 255, wide.subarray(1))).toThrow(/corrupt/);
    expect(() => decodeKnots(order, counts, narrow, s, 0.37, 1 / 255, Uint32Array.of(...wide, 7))).toThrow(/corrupt/);
  });

  it("refuses depth chunks out of order and counts that do not add up to the knots", () => {
    const counts = [2, 0, 3];
    const ks = new KnotStream([0, 1, 2], counts, 5, 1, 1);
    expect(() => ks.depths(2, [1, 1, 1])).toThrow(/expected 0/);
    expect(() => new KnotStream([0, 1, 2], counts, 6, 1, 1)).toThrow(/corrupt/);
  });
});

describe("the antipodal view (mirror of pri::antipode_ls)", () => {
  const n = 6;
  const counts = Array.from({ length: n * n }, (_, p) => (p * 5) % 4);
  const total = counts.reduce((a, c) => a + c, 0);
  const knots = new Float32Array(total * 2);
  let k = 0;
  for (const p of tileOrder(n, 4))
    for (let j = 0; j < counts[p]; j++, k++) {
      knots[2 * k] = Math.fround(0.25 + p * 0.01 + j * 1.5);
      knots[2 * k + 1] = Math.fround(((p + 3 * j) % 7) / 7);
    }
  const depth = 9.123;

  it("gives pixel (x, y) the list of (n − 1 − x, y), reversed at depth − t in f32", () => {
    const a = splinesFrom(n, 4, counts, knots.slice());
    const b = antipodeSplines(splinesFrom(n, 4, counts, knots.slice()), depth);
    for (let y = 0; y < n; y++)
      for (let x = 0; x < n; x++) {
        const p = y * n + x;
        const q = y * n + n - 1 - x;
        const c = a.index[2 * q + 1];
        expect(b.index[2 * p + 1]).toBe(c);
        for (let j = 0; j < c; j++) {
          const src = a.index[2 * q] + (c - 1 - j);
          const dst = b.index[2 * p] + j;
          expect(b.knots[2 * dst]).toBe(Math.max(0, Math.fround(Math.fround(depth) - a.knots[2 * src])));
          expect(b.knots[2 * dst + 1]).toBe(a.knots[2 * src + 1]);
        }
        for (let j = 1; j < c; j++) expect(b.knots[2 * (b.index[2 * p] + j)]).toBeGreaterThanOrEqual(b.knots[2 * (b.index[2 * p] + j - 1)]);
      }
  });

  it("is its own inverse, and mirrors the MM-PRI's rows", () => {
    const twice = antipodeSplines(antipodeSplines(splinesFrom(n, 4, counts, knots.slice()), depth), depth);
    const a = splinesFrom(n, 4, counts, knots);
    expect(Array.from(twice.index)).toEqual(Array.from(a.index));
    for (let i = 0; i < total; i++) {
      expect(Math.abs(twice.knots[2 * i] - a.knots[2 * i])).toBeLessThan(1e-5);
      expect(twice.knots[2 * i + 1]).toBe(a.knots[2 * i + 1]);
    }
    const mm = new Float32Array(n * n * 2).map((_, i) => i);
    const m = antipodeMm(mm, n);
    expect(Array.from(m.subarray(0, 2))).toEqual([2 * (n - 1), 2 * (n - 1) + 1]);
    expect(Array.from(antipodeMm(m, n))).toEqual(Array.from(mm));
  });
});

describe("a view's two layers (mirror of pri::layers::merge_layers)", () => {
  it("merge back into the spline, a base knot first where depths are equal", () => {
    const n = 9;
    const order = tileOrder(n, 4);
    const counts = Array.from({ length: n * n }, (_, p) => (p % 6 === 0 ? 0 : (p * 11) % 13));
    // Depths non-decreasing per pixel, with repeats (equal depth codes), and a base layer that
    // holds each list's ends, every repeat's later knot, and some others.
    const lists = counts.map((c, p) => {
      let t = 0;
      return Array.from({ length: c }, (_, j) => {
        t += (p + j) % 3 === 0 ? 0 : 0.25 * ((p * j) % 5 + 1);
        return [t, ((p * 31 + j * 17) % 100) / 100, 0] as [number, number, number];
      }).map((k, j, a) => {
        k[2] = j === 0 || j === a.length - 1 || (j + 1 < a.length && a[j + 1][0] === k[0]) || (p + j) % 4 === 0 ? 1 : 0;
        return k;
      });
    });
    const layer = (want: number) => {
      const c = counts.map((_, p) => lists[p].filter((k) => k[2] === want).length);
      const knots = new Float32Array(2 * c.reduce((a, v) => a + v, 0));
      let w = 0;
      for (const p of order) for (const k of lists[p]) if (k[2] === want) { knots[2 * w] = k[0]; knots[2 * w + 1] = k[1]; w++; }
      return splinesFrom(n, 4, c, knots);
    };
    const all = (() => {
      const knots = new Float32Array(2 * counts.reduce((a, v) => a + v, 0));
      let w = 0;
      for (const p of order) for (const k of lists[p]) { knots[2 * w] = k[0]; knots[2 * w + 1] = k[1]; w++; }
      return splinesFrom(n, 4, counts, knots);
    })();
    const merged = mergeLayers(order, layer(1), layer(0));
    expect(Array.from(merged.index)).toEqual(Array.from(all.index));
    expect(Array.from(merged.knots)).toEqual(Array.from(all.knots));
    expect(() => mergeLayers(order, layer(1), { ...layer(0), n: 3 })).toThrow(/corrupt/);
  });
  it("selects the k-th smallest as a sort does, with runs of equal values", () => {
    let seed = 7;
    const rnd = () => ((seed = (seed * 1103515245 + 12345) >>> 0) / 2 ** 32);
    for (let trial = 0; trial < 300; trial++) {
      const n = 1 + Math.floor(rnd() * 400);
      const levels = trial % 3 === 0 ? 3 : trial % 3 === 1 ? 40 : 1e6;
      const a = Float32Array.from({ length: n }, () => Math.floor(rnd() * levels) / 7);
      if (trial % 5 === 0) a.sort(); // sorted input
      const sorted = a.slice().sort();
      const k = Math.floor(rnd() * n);
      expect(select(a.slice(), k)).toBe(sorted[k]);
      expect(select(a.slice(), n >> 1)).toBe(sorted[n >> 1]);
    }
  });
  it("takes the median segment length as the core does: ⌊len/2⌋ of the sorted non-zero lengths of every 7th pixel", () => {
    // 10 × 10 pixels, pixel p with (p % 5) knots at depths 0, 1·f, 3·f, … (zero-length segments too).
    const n = 10;
    const index = new Uint32Array(n * n * 2);
    const knots: number[] = [];
    const want: number[] = [];
    for (let p = 0; p < n * n; p++) {
      const c = p % 5;
      index[2 * p] = knots.length / 2;
      index[2 * p + 1] = c;
      let t = 0;
      for (let j = 0; j < c; j++) {
        const step = j === 2 ? 0 : ((p * 13 + j * 7) % 11) / 4;
        t += j === 0 ? 0 : step;
        knots.push(t, 0.5);
        if (j > 0 && p % 7 === 0 && Math.fround(step) > 0) want.push(Math.fround(step));
      }
    }
    const s = { n, knots: Float32Array.from(knots), index };
    want.sort((a, b) => a - b);
    expect(want.length).toBeGreaterThan(5);
    expect(medianSegmentLength(s, 100)).toBe(want[Math.floor(want.length / 2)]);
    expect(medianSegmentLength({ n, knots: new Float32Array(0), index: new Uint32Array(n * n * 2) }, 100)).toBe(100 / 512);
  });
});
