// Offscreen images and their presentation. Every frame is drawn into the view's image (the
// store's resolution, `ImageTarget`), then drawn onto the canvas at the screen's device
// resolution with the zoom and pan (bilinear). While dragging between samples a frame may be
// drawn smaller still (`target(px)` of another ImageTarget) and stretched into the image.
import fullVert from "../shaders/fullscreen.vert?raw";
import { checked, startProgram } from "./context";

// Screen uv → image uv: the image point at the screen's centre is u_c, u_zoom screen widths
// per image width; outside the image, nothing.
const frag = `#version 300 es
precision highp float;
in vec2 v_uv;
uniform sampler2D u_img;
uniform vec2 u_c;
uniform float u_zoom;
uniform bool u_over;
out vec4 o_color;
void main() {
  vec2 q = u_c + (v_uv - 0.5) / u_zoom;
  if (any(lessThan(q, vec2(0.0))) || any(greaterThan(q, vec2(1.0)))) {
    // Drawn over another image (a closer sample of a region): that image shows there.
    if (u_over) discard;
    o_color = vec4(0.0);
    return;
  }
  o_color = texture(u_img, vec2(q.x, 1.0 - q.y));
}`;

const progs = new WeakMap<WebGL2RenderingContext, WebGLProgram>();

/** Start compiling the presenting program of `gl` (once): every frame ends with it. */
export function warmPresent(gl: WebGL2RenderingContext): void {
  if (!progs.has(gl)) progs.set(gl, startProgram(gl, fullVert, frag));
}

export class ImageTarget {
  private tex: WebGLTexture | null = null;
  fb: WebGLFramebuffer | null = null;
  size = 0;
  constructor(private gl: WebGL2RenderingContext) {
    // Compiled while the page fetches; checked when first presented.
    warmPresent(gl);
  }
  /** The image at `px` × `px` pixels, bound: what a renderer takes as its target. */
  target(px: number): { width: number; height: number; fb: WebGLFramebuffer } {
    const gl = this.gl;
    if (px !== this.size) {
      if (this.tex) gl.deleteTexture(this.tex);
      if (this.fb) gl.deleteFramebuffer(this.fb);
      this.tex = gl.createTexture()!;
      gl.bindTexture(gl.TEXTURE_2D, this.tex);
      gl.texStorage2D(gl.TEXTURE_2D, 1, gl.RGBA8, px, px);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
      this.fb = gl.createFramebuffer()!;
      gl.bindFramebuffer(gl.FRAMEBUFFER, this.fb);
      gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, this.tex, 0);
      this.size = px;
    }
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.fb);
    return { width: px, height: px, fb: this.fb! };
  }
  /** This image drawn into `dst` (`w` × `h`; null: the canvas), the image point `c` (uv, row 0 at
   * the top) at its centre, magnified `zoom` times; `over`: only where it lies, over what is there. */
  present(dst: WebGLFramebuffer | null, w: number, h: number, c: [number, number] = [0.5, 0.5], zoom = 1, over = false) {
    const gl = this.gl;
    const p = checked(gl, progs.get(gl)!);
    gl.bindFramebuffer(gl.FRAMEBUFFER, dst);
    gl.viewport(0, 0, w, h);
    gl.disable(gl.BLEND);
    gl.disable(gl.SCISSOR_TEST);
    gl.useProgram(p);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, this.tex);
    gl.uniform1i(gl.getUniformLocation(p, "u_img"), 0);
    gl.uniform2f(gl.getUniformLocation(p, "u_c"), c[0], c[1]);
    gl.uniform1f(gl.getUniformLocation(p, "u_zoom"), zoom);
    gl.uniform1i(gl.getUniformLocation(p, "u_over"), over ? 1 : 0);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
  }
  /** RGBA8 of the image, rows from the bottom (as readPixels gives them). */
  read(): Uint8Array {
    const gl = this.gl;
    const px = new Uint8Array(this.size * this.size * 4);
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.fb);
    gl.readPixels(0, 0, this.size, this.size, gl.RGBA, gl.UNSIGNED_BYTE, px);
    return px;
  }
  bytes() {
    return this.size * this.size * 4;
  }
}
