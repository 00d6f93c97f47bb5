import { describe, expect, it } from "vitest";
import { ViewCache } from "./cache";

const dirs = new Map<number, { direction: number[]; level: number }>([
  [0, { direction: [1, 0, 0], level: 0 }],
  [1, { direction: [0, 1, 0], level: 0 }],
  [2, { direction: [0.9, 0.436, 0], level: 1 }],
  [3, { direction: [-1, 0, 0], level: 0 }],
]);

describe("view cache", () => {
  it("fetches the visible view alone, then coarse levels, then by angle, within the in-flight limit", () => {
    const c = new ViewCache<number>({ cpuBudgetBytes: 1e9, maxInFlight: 2 }, dirs);
    for (const id of [3, 2, 1, 0]) c.want(id);
    c.visible = 2;
    expect(c.next([1, 0, 0])).toEqual([2]);
    expect(c.next([1, 0, 0])).toEqual([]); // the visible view is in flight: nothing else starts
    expect(c.idleFor()).toBe(false);
    c.done(2, 20, 100);
    // Its data still arriving (splines after the MM-PRI): still nothing else.
    expect(c.next([1, 0, 0], true)).toEqual([]);
    expect(c.idleFor(true)).toBe(false);
    expect(c.idleFor()).toBe(true);
    expect(c.next([1, 0, 0])).toEqual([0, 1]);
    expect(c.next([1, 0, 0])).toEqual([]); // two in flight
    c.done(0, 0, 100);
    expect(c.next([1, 0, 0])).toEqual([3]);
  });
  it("starts a newly visible view at once, beyond the in-flight limit", () => {
    const c = new ViewCache<number>({ cpuBudgetBytes: 1e9, maxInFlight: 1 }, dirs);
    c.visible = 0;
    c.done(0, 0, 100);
    for (const id of [1, 3]) c.want(id);
    expect(c.next([1, 0, 0])).toEqual([1]);
    expect(c.next([1, 0, 0])).toEqual([]);
    c.visible = 3;
    expect(c.next([-1, 0, 0])).toEqual([3]);
    expect(c.entries.get(3)!.state).toBe("fetching");
    // The prefetch of 1 given up for it: queued again, and started once 3 is in.
    c.requeue(1);
    expect(c.entries.get(1)!.state).toBe("queued");
    expect(c.next([-1, 0, 0])).toEqual([]);
    c.done(3, 3, 100);
    expect(c.next([-1, 0, 0])).toEqual([1]);
    c.requeue(3); // held: stays
    expect(c.entries.get(3)!.state).toBe("decoded");
  });
  it("evicts over budget: prefetched before shown, far before near, never the visible view", () => {
    const c = new ViewCache<number>({ cpuBudgetBytes: 250, maxInFlight: 4 }, dirs);
    for (const id of [0, 1, 2, 3]) c.done(id, id, 100);
    c.shown(1);
    c.shown(0); // 0 visible now; 1 is a recent (shown) view
    expect(c.evict([1, 0, 0])).toEqual([3, 2]);
    expect([...c.entries.keys()].sort()).toEqual([0, 1]);
    c.opts.cpuBudgetBytes = 0;
    expect(c.evict([1, 0, 0])).toEqual([1]);
    expect(c.get(0)).toBe(0);
  });
  it("retries a failed view when wanted again", () => {
    const c = new ViewCache<number>({ cpuBudgetBytes: 1e9, maxInFlight: 1 }, dirs);
    c.want(0);
    c.next([1, 0, 0]);
    c.failed(0, "boom");
    expect(c.entries.get(0)!.state).toBe("failed");
    c.want(0);
    expect(c.entries.get(0)!.state).toBe("queued");
  });
});
