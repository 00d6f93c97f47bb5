// Where the client runs. In its own tab (`pixelray serve`) it keeps its state in the URL hash
// and reads the server over HTTP. Embedded in a notebook (python/pixelray/notebook.py: an
// iframe that the widget in ./widget.ts writes) it has no server of its own: every request is
// passed through a MessagePort to the widget, which asks the kernel, and its state goes to the
// widget's synced traits instead of the URL.

/** What the widget puts into the embedded page: the state to start from. */
interface Embed {
  hash: string;
}

/** A request passed through the bridge, and its answer. */
export interface BridgeRequest {
  id: number;
  method: string;
  /** The path and query, e.g. `/api/datasets` or `/stores/NAME/views/000000/mm/c/0/0/0`. */
  path: string;
  headers: Record<string, string>;
}
export interface BridgeReply {
  id: number;
  status: number;
  statusText: string;
  headers: Record<string, string>;
  body: ArrayBuffer;
}

const embed = (globalThis as { PIXELRAY_EMBED?: Embed }).PIXELRAY_EMBED;

/** Requests resolve against this origin where the page has no URL of its own (an iframe's
 * `srcdoc`, a worker made from a blob); only their paths go through the bridge. */
const BRIDGE_ORIGIN = "http://pixelray.invalid/";

let port: MessagePort | undefined;
const waiting = new Map<number, (r: BridgeReply) => void>();
let nextId = 0;

/** Send this thread's requests through `p` (the widget answers on it). */
export function useBridge(p: MessagePort): void {
  port = p;
  p.onmessage = (e: MessageEvent<BridgeReply>) => {
    const done = waiting.get(e.data.id);
    waiting.delete(e.data.id);
    done?.(e.data);
  };
}

/** Whether this thread's requests go through the bridge. */
export const bridged = () => port !== undefined;

/** The base that a relative URL of the API or a store resolves against. */
export const baseUrl = () => (port ? BRIDGE_ORIGIN : self.location.href);

/** `fetch`, or through the bridge where the page is embedded (the same statuses and bodies:
 * the kernel answers with the server's own app). */
export function transportFetch(input: RequestInfo | URL, init?: RequestInit): Promise<Response> {
  const p = port;
  if (!p) return fetch(input, init);
  const req = input instanceof Request ? input : new Request(new URL(String(input), BRIDGE_ORIGIN), init);
  if (req.method !== "GET" && req.method !== "HEAD")
    return Promise.resolve(new Response(JSON.stringify({ error: "a notebook's viewer only reads its store" }), { status: 405 }));
  const url = new URL(req.url);
  const headers: Record<string, string> = {};
  req.headers.forEach((v, k) => (headers[k] = v));
  const id = nextId++;
  return new Promise<Response>((resolve) => {
    waiting.set(id, (r) => resolve(new Response(r.status === 204 || r.status === 304 ? null : r.body, { status: r.status, statusText: r.statusText, headers: r.headers })));
    p.postMessage({ id, method: req.method, path: url.pathname + url.search, headers } satisfies BridgeRequest);
  });
}

/** A new bridge port of the widget's (the page asks for one per thread that reads). */
function connect(): MessagePort {
  const ch = new MessageChannel();
  window.parent.postMessage({ pixelray: "connect" }, "*", [ch.port2]);
  return ch.port1;
}

/** Whether the page is embedded in a notebook's widget. */
export const embedded = embed !== undefined;

/** The page's starting state (a URL hash). */
export function initialHash(): string {
  if (!embed) return location.hash;
  useBridge(connect());
  return embed.hash;
}

// While a state from the widget is applied, the page's own saves are held and only the last is
// posted: the kernel sees the state it set, not the steps the page takes to it.
let holding = false;
let held: string | null = null;

/** Keep the page's state: in the URL, or in the widget's traits. */
export function saveHash(hash: string): void {
  if (!embed) history.replaceState(null, "", hash);
  else if (holding) held = hash;
  else window.parent.postMessage({ pixelray: "state", hash }, "*");
}

/** Embedded: `apply` gets each state the widget sets (a trait set in the kernel), to show in place. */
export function onStateFromHost(apply: (hash: string) => void): void {
  if (!embed) return;
  window.addEventListener("message", (e: MessageEvent) => {
    const m = e.data as { pixelray?: string; hash?: unknown } | null;
    if (e.source !== window.parent || m?.pixelray !== "set" || typeof m.hash !== "string") return;
    holding = true;
    held = null;
    try {
      apply(m.hash);
    } finally {
      holding = false;
      if (held !== null) saveHash(held);
    }
  });
}

/** Start the page again from `hash` (another dataset). */
export function reloadWith(hash: string): void {
  if (embed) {
    window.parent.postMessage({ pixelray: "reload", hash }, "*");
    return;
  }
  location.hash = hash;
  location.reload();
}

/** Hand a fetch worker its own bridge port where the page is embedded. */
export function wireWorker(w: Worker): Worker {
  if (embed) {
    const p = connect();
    w.postMessage({ bridge: p }, [p]);
  }
  return w;
}
