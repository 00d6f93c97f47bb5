import { afterEach, describe, expect, it, vi } from "vitest";
import { viewFiles, type Manifest } from "./store";

/** A fetch whose answers the test gives, file by file; `asked`: the paths in the order asked. */
function heldFetch() {
  const asked: string[] = [];
  const answer = new Map<string, (r: Response) => void>();
  vi.stubGlobal("self", { location: { href: "http://pixelray.test/" } });
  vi.stubGlobal("fetch", (input: Request | string) => {
    const path = new URL(typeof input === "string" ? input : input.url, "http://pixelray.test/").pathname;
    asked.push(path);
    return new Promise<Response>((resolve) => answer.set(path, resolve));
  });
  const give = (path: string, body: string | Uint8Array<ArrayBuffer>) => {
    const r = answer.get(path);
    if (!r) throw new Error(`${path} was not asked for`);
    r(new Response(body));
  };
  return { asked, give };
}

/** The group's manifest and the MM-PRI's files answered. */
function mmIn(give: (path: string, body: string | Uint8Array<ArrayBuffer>) => void, g: string) {
  give(`${g}/zarr.json`, JSON.stringify({ attributes: { view_id: 0 } }));
  give(`${g}/mm/zarr.json`, "{}");
  give(`${g}/mm/c/0/0/0`, new Uint8Array(8));
}

/** Lets the page's promise chains run. */
const settle = () => new Promise((r) => setTimeout(r, 0));

const manifest = (formatVersion: number) =>
  ({ format_version: formatVersion, views: [{ id: 0, level: 0, direction: [0, 0, 1], up: [0, 1, 0] }] }) as unknown as Manifest;

afterEach(() => vi.unstubAllGlobals());

describe("a view's files (viewFiles)", () => {
  it("asks for the base layer's knots once the MM-PRI is in, before their metadata arrives, and not the refinement", async () => {
    const { asked, give } = heldFetch();
    const g = "/stores/x/views/000000";
    viewFiles("/stores/x", manifest(5), 0, undefined, true);
    await settle();
    // At once: the group's manifest, the MM-PRI, and the base layer's metadata and counts.
    expect(new Set(asked)).toEqual(new Set([`${g}/zarr.json`, `${g}/mm/zarr.json`, `${g}/mm/c/0/0/0`, `${g}/ls_counts/zarr.json`,
      `${g}/ls_t/zarr.json`, `${g}/ls_s/zarr.json`, `${g}/ls_t_wide/zarr.json`, `${g}/ls_counts/c/0/0`]));
    give(`${g}/zarr.json`, JSON.stringify({ attributes: { view_id: 0 } }));
    give(`${g}/mm/zarr.json`, "{}");
    await settle();
    expect(asked.filter((p) => p.endsWith("/c/0"))).toEqual([]);
    give(`${g}/mm/c/0/0/0`, new Uint8Array(8));
    await settle();
    // The knots' files, whose metadata has not come yet; the refinement waits for the base layer.
    expect(asked.filter((p) => p.endsWith("/c/0")).sort()).toEqual([`${g}/ls_s/c/0`, `${g}/ls_t/c/0`, `${g}/ls_t_wide/c/0`]);
    expect(asked.some((p) => p.includes("ls_refine"))).toBe(false);
  });

  it("asks for no knots for an MM mode, and for no wide depth codes before format 5", async () => {
    const mm = heldFetch();
    const g = "/stores/x/views/000000";
    viewFiles("/stores/x", manifest(5), 0, undefined, false);
    await settle();
    mmIn(mm.give, g);
    await settle();
    expect(new Set(mm.asked)).toEqual(new Set([`${g}/zarr.json`, `${g}/mm/zarr.json`, `${g}/mm/c/0/0/0`]));
    vi.unstubAllGlobals();

    const f4 = heldFetch();
    viewFiles("/stores/x", manifest(4), 0, undefined, true);
    await settle();
    mmIn(f4.give, g);
    await settle();
    expect(f4.asked.filter((p) => p.endsWith("/c/0")).sort()).toEqual([`${g}/ls_s/c/0`, `${g}/ls_t/c/0`]);
    expect(f4.asked.some((p) => p.includes("wide"))).toBe(false);
  });
});

describe("the page's first API answers (the server's pixelray-boot element)", () => {
  it("are taken from the page once each, and asked of the API after that or where the page has none", async () => {
    const { asked, give } = heldFetch();
    const list = [{ name: "a", url: "/stores/a/", status: "complete", views: 12, image_px: 16 }];
    const a = { format_version: 5, views: [] };
    vi.stubGlobal("document", { getElementById: (id: string) => (id === "pixelray-boot" ? { textContent: JSON.stringify({ datasets: list, manifests: { a } }) } : null) });
    vi.resetModules();
    const store = await import("./store");
    expect(await store.datasets()).toEqual(list);
    expect(await store.manifest("a")).toEqual(a);
    expect(asked).toEqual([]);
    // Another dataset's manifest, and the answers again, come from the API.
    void store.manifest("b");
    void store.datasets();
    void store.manifest("a");
    await settle();
    expect(asked).toEqual(["/api/datasets/b", "/api/datasets", "/api/datasets/a"]);
    give("/api/datasets/b", "{}");
    vi.unstubAllGlobals();

    const none = heldFetch();
    vi.stubGlobal("document", { getElementById: () => null });
    vi.resetModules();
    void (await import("./store")).datasets();
    await settle();
    expect(none.asked).toEqual(["/api/datasets"]);
  });
});
