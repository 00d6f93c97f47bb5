// The notebook's viewer (python/pixelray/notebook.py, an anywidget): the browser client in an
// iframe, its requests answered by the kernel and its state mirrored in the widget's traits.
// - The iframe's page is the client's own HTML with the single-file client (client.js, built
//   by vite.widget.config.ts) as a blob module; host.ts inside it connects a MessagePort per
//   thread that reads, and each request on it is sent to the kernel as a custom message,
//   which runs the server's app on it and answers with the response's status and bytes.
// - The page posts its state (the URL hash it would keep) on every change: the traits `state`,
//   `mode`, `direction`, `zoom`, `center`, `tf`, `tf_points` and `density` follow it. A trait the
//   kernel sets is posted to the page, which shows it in place (host.ts `onStateFromHost`).
import { decodeState, encodeState, type UrlState } from "./state/url";
import type { BridgeReply, BridgeRequest } from "./host";

/** The part of anywidget's model this module uses. */
interface Model {
  get(name: string): unknown;
  set(name: string, value: unknown): void;
  save_changes(): void;
  send(content: unknown, callbacks?: unknown, buffers?: ArrayBuffer[]): void;
  on(event: string, cb: (...a: never[]) => void): void;
  off(event: string, cb: (...a: never[]) => void): void;
}

/** The traits that change what the page shows when the kernel sets them. */
const STATE_TRAITS = ["mode", "direction", "zoom", "center", "tf", "tf_points", "density"] as const;

/** The page's state with the traits put in (those the kernel may have set). */
export function stateOfTraits(get: (name: string) => unknown): UrlState {
  const s = decodeState(String(get("state") ?? ""));
  s.dataset = String(get("dataset"));
  s.mode = String(get("mode"));
  const d = get("direction") as number[];
  if (Array.isArray(d) && d.length === 3) s.dir = [d[0], d[1], d[2]];
  const z = get("zoom");
  if (typeof z === "number") s.zoom = z;
  const c = get("center") as number[];
  if (Array.isArray(c) && c.length === 2) s.at = [c[0], c[1]];
  s.tf = String(get("tf"));
  const pts = get("tf_points") as number[][];
  s.points = s.tf === "custom" && Array.isArray(pts) && pts.length > 0 ? pts : undefined;
  const den = get("density");
  s.density = typeof den === "number" ? den : undefined;
  return s;
}

/** The traits of a page's state. */
export function traitsOfState(hash: string): Record<string, unknown> {
  const s = decodeState(hash);
  return { state: hash, mode: s.mode, direction: s.dir, zoom: s.zoom, center: s.at, tf: s.tf, tf_points: s.points ?? [], density: s.density ?? null };
}

/** Whether two states show the same thing in the traits' terms (a direction, zoom and centre
 * within 1e-3: the URL keeps four digits). */
export function sameTraits(a: UrlState, b: UrlState): boolean {
  const d = Math.hypot(a.dir[0] - b.dir[0], a.dir[1] - b.dir[1], a.dir[2] - b.dir[2]);
  const view2d = Math.abs(a.zoom - b.zoom) < 1e-3 && Math.hypot(a.at[0] - b.at[0], a.at[1] - b.at[1]) < 1e-3;
  return a.mode === b.mode && d < 1e-3 && view2d && a.tf === b.tf && a.density === b.density
    && JSON.stringify(a.points ?? []) === JSON.stringify(b.points ?? []) && a.dataset === b.dataset;
}

/** The iframe's document: the client's HTML with its scripts replaced by the embedded client. */
function pageOf(html: string, clientUrl: string, hash: string): string {
  const doc = new DOMParser().parseFromString(html, "text/html");
  for (const el of doc.querySelectorAll('script, link[rel="modulepreload"], link[rel="icon"]')) el.remove();
  const boot = doc.createElement("script");
  boot.textContent = `window.PIXELRAY_EMBED = ${JSON.stringify({ hash })};`;
  const main = doc.createElement("script");
  main.type = "module";
  main.src = clientUrl;
  doc.body.append(boot, main);
  return "<!doctype html>\n" + doc.documentElement.outerHTML;
}

function render({ model, el }: { model: Model; el: HTMLElement }): () => void {
  const frame = document.createElement("iframe");
  frame.title = "pixelray viewer";
  frame.style.cssText = `width: 100%; border: 0; display: block; height: ${Number(model.get("height")) || 600}px;`;
  el.appendChild(frame);
  const clientUrl = URL.createObjectURL(new Blob([String(model.get("_client_js"))], { type: "text/javascript" }));
  // This view's requests, by id (several views of one widget share its messages).
  const tag = Math.random().toString(36).slice(2);
  const asked = new Map<string, { port: MessagePort; id: number }>();
  let next = 0;
  let applying = false;
  let reload: ReturnType<typeof setTimeout> | undefined;
  // The state the page shows (its last post, or the one it was started from), and whether the
  // page of the last load is up (it has connected), so that a state is set in it in place.
  let shown = "";
  let up = false;

  const load = (hash: string) => {
    shown = hash;
    up = false;
    frame.srcdoc = pageOf(String(model.get("_client_html")), clientUrl, hash);
  };
  const onPage = (e: MessageEvent) => {
    if (e.source !== frame.contentWindow || typeof e.data !== "object" || e.data === null) return;
    const m = e.data as { pixelray?: string; hash?: string };
    if (m.pixelray === "connect" && e.ports[0]) {
      up = true;
      const port = e.ports[0];
      port.onmessage = (r: MessageEvent<BridgeRequest>) => {
        const id = `${tag}:${next++}`;
        asked.set(id, { port, id: r.data.id });
        model.send({ type: "request", id, method: r.data.method, path: r.data.path, headers: r.data.headers });
      };
    } else if (m.pixelray === "state" && typeof m.hash === "string") {
      shown = m.hash;
      applying = true;
      for (const [k, v] of Object.entries(traitsOfState(m.hash))) model.set(k, v);
      model.save_changes();
      applying = false;
    } else if (m.pixelray === "reload" && typeof m.hash === "string") {
      load(m.hash);
    }
  };
  const onKernel = (msg: { type?: string; id?: string; status?: number; status_text?: string; headers?: Record<string, string> }, buffers: DataView[] = []) => {
    if (msg.type !== "reply" || typeof msg.id !== "string") return;
    const to = asked.get(msg.id);
    if (!to) return;
    asked.delete(msg.id);
    const b = buffers[0];
    const body = b ? (b.buffer.slice(b.byteOffset, b.byteOffset + b.byteLength) as ArrayBuffer) : new ArrayBuffer(0);
    const reply: BridgeReply = { id: to.id, status: msg.status ?? 500, statusText: msg.status_text ?? "", headers: msg.headers ?? {}, body };
    to.port.postMessage(reply, [body]);
  };
  // The kernel set a trait: the page shows it in place (host.ts `onStateFromHost`), or starts
  // from it if it is still loading; once for traits set together, and not for the kernel's echo
  // of the page's own state (e.g. a direction it normalised).
  const onTrait = () => {
    if (applying) return;
    clearTimeout(reload);
    reload = setTimeout(() => {
      const want = stateOfTraits((k) => model.get(k));
      if (sameTraits(want, decodeState(shown))) return;
      const hash = encodeState(want);
      if (up && frame.contentWindow) {
        shown = hash;
        frame.contentWindow.postMessage({ pixelray: "set", hash }, "*");
      } else load(hash);
    }, 0);
  };
  const onHeight = () => (frame.style.height = `${Number(model.get("height")) || 600}px`);
  window.addEventListener("message", onPage);
  model.on("msg:custom", onKernel);
  for (const t of STATE_TRAITS) model.on(`change:${t}`, onTrait);
  model.on("change:height", onHeight);
  load(encodeState(stateOfTraits((k) => model.get(k))));
  return () => {
    clearTimeout(reload);
    window.removeEventListener("message", onPage);
    model.off("msg:custom", onKernel);
    for (const t of STATE_TRAITS) model.off(`change:${t}`, onTrait);
    model.off("change:height", onHeight);
    URL.revokeObjectURL(clientUrl);
  };
}

export default { render };
