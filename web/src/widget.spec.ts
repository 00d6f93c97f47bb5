import { describe, expect, it } from "vitest";
import { sameTraits, stateOfTraits, traitsOfState } from "./widget";
import { decodeState, encodeState, DEFAULT_STATE } from "./state/url";
import { bridged, transportFetch, useBridge, type BridgeReply, type BridgeRequest } from "./host";

describe("the notebook widget's traits", () => {
  it("are the page's state, and the state the traits", () => {
    const s = { ...DEFAULT_STATE, dataset: "head", mode: "lmip", dir: [0.6, 0.8, 0] as [number, number, number], tf: "custom",
      points: [[0, 0, 0, 0, 0], [1, 1, 0.5, 0, 1]], density: 2.5, zoom: 3, at: [0.25, 0.6] as [number, number] };
    const hash = encodeState(s);
    const t = traitsOfState(hash);
    expect(t).toMatchObject({ state: hash, mode: "lmip", tf: "custom", density: 2.5, zoom: 3, center: [0.25, 0.6] });
    expect(t.tf_points).toEqual(s.points);
    const back = stateOfTraits((k) => (k === "dataset" ? "head" : t[k]));
    expect(encodeState(back)).toBe(hash);
    // A preset carries no points, and a trait set in the kernel wins over the page's last state.
    const set = stateOfTraits((k) => ({ ...t, dataset: "head", tf: "ct_bone", mode: "mip", direction: [0, 0, 1] })[k]);
    expect(set.points).toBeUndefined();
    expect([set.tf, set.mode, set.dir]).toEqual(["ct_bone", "mip", [0, 0, 1]]);
    expect(set.thr).toBe(decodeState(hash).thr);
  });
  it("tell the kernel's echo of a state from a change", () => {
    const a = decodeState(encodeState({ ...DEFAULT_STATE, dir: [0.5257, -0.8507, 0] }));
    const echo = { ...a, dir: [0.52571, -0.85069, 0] as [number, number, number] };
    expect(sameTraits(a, echo)).toBe(true);
    expect(sameTraits(a, { ...a, mode: "mop" })).toBe(false);
    expect(sameTraits(a, { ...a, dir: [0.6, -0.8, 0] })).toBe(false);
    expect(sameTraits(a, { ...a, density: 3 })).toBe(false);
    expect(sameTraits(a, { ...a, zoom: 2 })).toBe(false);
    expect(sameTraits(a, { ...a, at: [0.5, 0.4] })).toBe(false);
  });
});

describe("the bridge", () => {
  it("passes a read to the port and its answer back as a Response", async () => {
    const ch = new MessageChannel();
    const seen: BridgeRequest[] = [];
    ch.port2.onmessage = (e: MessageEvent<BridgeRequest>) => {
      seen.push(e.data);
      const body = new TextEncoder().encode(e.data.path === "/api/datasets" ? "[]" : "").buffer as ArrayBuffer;
      const status = e.data.path === "/api/datasets" ? 200 : 404;
      ch.port2.postMessage({ id: e.data.id, status, statusText: "", headers: { "content-type": "application/json" }, body } satisfies BridgeReply, [body]);
    };
    expect(bridged()).toBe(false);
    useBridge(ch.port1);
    expect(bridged()).toBe(true);
    const ok = await transportFetch("/api/datasets");
    expect([ok.status, await ok.text(), ok.headers.get("content-type")]).toEqual([200, "[]", "application/json"]);
    const missing = await transportFetch(new Request("http://pixelray.invalid/stores/x/a?b=1", { headers: { Range: "bytes=0-3" } }));
    expect(missing.status).toBe(404);
    expect(seen.map((r) => [r.method, r.path])).toEqual([["GET", "/api/datasets"], ["GET", "/stores/x/a?b=1"]]);
    expect(seen[1].headers.range).toBe("bytes=0-3");
    // It only reads.
    expect((await transportFetch("/api/datasets/x/views", { method: "POST", body: "{}" })).status).toBe(405);
    expect(seen.length).toBe(2);
    ch.port1.close();
  });
});
