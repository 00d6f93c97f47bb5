/** The 2D context of a small UI canvas that is redrawn while the user drags (the TF editor, the
 * overlay, the view-sphere map), backed by CPU memory rather than GPU commands.
 *
 * Chromium runs an accelerated 2D canvas's drawing on the GPU process's main thread, the same
 * thread that composites the page and runs WebGL. A few hundred small fills and strokes per
 * redraw are then queued behind the view's own frame; with a software GPU (SwiftShader: a
 * machine or VM without one) they cost tens of ms a frame and delay the next input event by as
 * much (bench/drag_bench.mjs: input to frame during a TF drag, p50 ≈ 130 ms accelerated, 85 ms
 * CPU-backed). Drawn on the CPU, a canvas of this size costs well under a millisecond, and is
 * uploaded once per frame. `willReadFrequently` is the standard way to ask for that backing
 * (HTML: "the canvas should be optimised for readback", which browsers implement as CPU memory);
 * the first getContext call fixes a canvas's backing, so every call for these canvases goes
 * through here. */
export function uiContext2d(c: HTMLCanvasElement): CanvasRenderingContext2D {
  const g = c.getContext("2d", { willReadFrequently: true });
  if (!g) throw new Error("this browser gives no 2D canvas");
  return g;
}
