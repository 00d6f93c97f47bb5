// WebGL2 set-up: context, programs, textures. Errors are sentences the page shows.

export class GlError extends Error {}

export function createContext(canvas: HTMLCanvasElement | OffscreenCanvas): WebGL2RenderingContext {
  const gl = canvas.getContext("webgl2", { antialias: false, premultipliedAlpha: true, preserveDrawingBuffer: true }) as WebGL2RenderingContext | null;
  if (!gl) throw new GlError("This browser has no WebGL2, which pixelray needs to render on the GPU.");
  gl.getExtension("EXT_color_buffer_float");
  return gl;
}

/** The shaders of a program whose compile and link were issued and whose status was not asked yet. */
const unchecked = new WeakMap<WebGLProgram, [WebGLShader, WebGLShader]>();

/** Issue a program's compile and link without asking their status: asking blocks until the GPU
 * process has compiled it (in SwiftShader, 100 ms and more), time a page can spend fetching
 * instead. `checked` asks, once, before the program is used. */
export function startProgram(gl: WebGL2RenderingContext, vert: string, frag: string): WebGLProgram {
  const make = (type: number, src: string) => {
    const s = gl.createShader(type)!;
    gl.shaderSource(s, src);
    gl.compileShader(s);
    return s;
  };
  const p = gl.createProgram()!;
  const vs = make(gl.VERTEX_SHADER, vert);
  const fs = make(gl.FRAGMENT_SHADER, frag);
  gl.attachShader(p, vs);
  gl.attachShader(p, fs);
  gl.linkProgram(p);
  unchecked.set(p, [vs, fs]);
  return p;
}

/** `p` once its compile and link are known to have worked (asked on the first call only). */
export function checked(gl: WebGL2RenderingContext, p: WebGLProgram): WebGLProgram {
  const shaders = unchecked.get(p);
  if (!shaders) return p;
  unchecked.delete(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) {
    for (const s of shaders) if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new GlError(`shader does not compile: ${gl.getShaderInfoLog(s)}`);
    throw new GlError(`shader program does not link: ${gl.getProgramInfoLog(p)}`);
  }
  return p;
}

export function program(gl: WebGL2RenderingContext, vert: string, frag: string): WebGLProgram {
  return checked(gl, startProgram(gl, vert, frag));
}

export interface Tex {
  tex: WebGLTexture;
  width: number;
  height: number;
  bytes: number;
}

export function texture(gl: WebGL2RenderingContext): WebGLTexture {
  const t = gl.createTexture()!;
  gl.bindTexture(gl.TEXTURE_2D, t);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
  return t;
}

/** The texel formats the renderers use: internal format, format, type, bytes per texel. */
export type Format = "rg32f" | "rgba32f" | "r16ui" | "rg32ui";
function formatOf(gl: WebGL2RenderingContext, f: Format): [number, number, number, number] {
  switch (f) {
    case "rg32f":
      return [gl.RG32F, gl.RG, gl.FLOAT, 8];
    case "rgba32f":
      return [gl.RGBA32F, gl.RGBA, gl.FLOAT, 16];
    case "r16ui":
      return [gl.R16UI, gl.RED_INTEGER, gl.UNSIGNED_SHORT, 2];
    case "rg32ui":
      return [gl.RG32UI, gl.RG_INTEGER, gl.UNSIGNED_INT, 8];
  }
}

/** Upload `data` as a `w × h` texture of `format`, reusing `old`'s texture object if given. */
export function upload(gl: WebGL2RenderingContext, format: Format, w: number, h: number, data: ArrayBufferView, old?: Tex): Tex {
  const [internal, fmt, type, bpt] = formatOf(gl, format);
  const tex = old?.tex ?? texture(gl);
  gl.bindTexture(gl.TEXTURE_2D, tex);
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
  gl.texImage2D(gl.TEXTURE_2D, 0, internal, w, h, 0, fmt, type, data);
  return { tex, width: w, height: h, bytes: w * h * bpt };
}

/** Rows [y0, y0 + rows) of a 16-bit texture (an incremental grid update). */
export function updateR16UIRows(gl: WebGL2RenderingContext, t: Tex, data: Uint16Array, y0: number, rows: number): void {
  gl.bindTexture(gl.TEXTURE_2D, t.tex);
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 2);
  gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, y0, t.width, rows, gl.RED_INTEGER, gl.UNSIGNED_SHORT, data.subarray(y0 * t.width, (y0 + rows) * t.width));
}
