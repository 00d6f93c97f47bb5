// WebGL2 set-up: context, programs, textures. Errors are sentences the page shows.

export class GlError extends Error {}

export function createContext(canvas: HTMLCanvasElement | OffscreenCanvas): WebGL2RenderingContext {
  const gl = canvas.getContext("webgl2", { antialias: false, premultipliedAlpha: true, preserveDrawingBuffer: true }) as WebGL2RenderingContext | null;
  if (!gl) throw new GlError("This browser has no WebGL2, which pixelray needs to render on the GPU.");
  gl.getExtension("EXT_color_buffer_float");
  return gl;
}

export function program(gl: WebGL2RenderingContext, vert: string, frag: string): WebGLProgram {
  const make = (type: number, src: string) => {
    const s = gl.createShader(type)!;
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new GlError(`shader does not compile: ${gl.getShaderInfoLog(s)}`);
    return s;
  };
  const p = gl.createProgram()!;
  gl.attachShader(p, make(gl.VERTEX_SHADER, vert));
  gl.attachShader(p, make(gl.FRAGMENT_SHADER, frag));
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new GlError(`shader program does not link: ${gl.getProgramInfoLog(p)}`);
  return p;
}

export interface Tex {
  tex: WebGLTexture;
  width: number;
  height: number;
  bytes: number;
}

function texture(gl: WebGL2RenderingContext): WebGLTexture {
  const t = gl.createTexture()!;
  gl.bindTexture(gl.TEXTURE_2D, t);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
  return t;
}

export function uploadRG32F(gl: WebGL2RenderingContext, data: Float32Array, w: number, h: number, old?: Tex): Tex {
  const tex = old?.tex ?? texture(gl);
  gl.bindTexture(gl.TEXTURE_2D, tex);
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RG32F, w, h, 0, gl.RG, gl.FLOAT, data);
  return { tex, width: w, height: h, bytes: w * h * 8 };
}

export function uploadRGBA32F(gl: WebGL2RenderingContext, data: Float32Array, w: number, h: number, old?: Tex): Tex {
  const tex = old?.tex ?? texture(gl);
  gl.bindTexture(gl.TEXTURE_2D, tex);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, w, h, 0, gl.RGBA, gl.FLOAT, data);
  return { tex, width: w, height: h, bytes: w * h * 16 };
}

export function uploadR16UI(gl: WebGL2RenderingContext, data: Uint16Array, w: number, h: number, old?: Tex): Tex {
  const tex = old?.tex ?? texture(gl);
  gl.bindTexture(gl.TEXTURE_2D, tex);
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 2);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.R16UI, w, h, 0, gl.RED_INTEGER, gl.UNSIGNED_SHORT, data);
  return { tex, width: w, height: h, bytes: w * h * 2 };
}

/** Rows [y0, y0 + rows) of a 16-bit texture (an incremental grid update). */
export function updateR16UIRows(gl: WebGL2RenderingContext, t: Tex, data: Uint16Array, y0: number, rows: number): void {
  gl.bindTexture(gl.TEXTURE_2D, t.tex);
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 2);
  gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, y0, t.width, rows, gl.RED_INTEGER, gl.UNSIGNED_SHORT, data.subarray(y0 * t.width, (y0 + rows) * t.width));
}
