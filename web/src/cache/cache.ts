// The view-sample cache of README.md: states, priority tiers, byte budgets, eviction.
export type State = "queued" | "fetching" | "decoded" | "on_gpu" | "failed";

export interface Entry<T> {
  id: number;
  state: State;
  level: number;
  bytes: number;
  data?: T;
  lastUsed: number;
  error?: string;
}

export interface CacheOptions {
  cpuBudgetBytes: number;
  maxInFlight: number;
}

export function angle(a: number[], b: number[]): number {
  const d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  return Math.acos(Math.min(1, Math.max(-1, d)));
}

export class ViewCache<T> {
  readonly entries = new Map<number, Entry<T>>();
  private clock = 0;
  visible = -1;
  constructor(
    readonly opts: CacheOptions,
    private dirs: Map<number, { direction: number[]; level: number }>,
  ) {}

  /** The views to fetch now, best first: visible, then by level, then by angle to `dir`. */
  rank(dir: number[], candidates: number[]): number[] {
    return [...candidates].sort((a, b) => {
      if (a === this.visible) return -1;
      if (b === this.visible) return 1;
      const da = this.dirs.get(a)!;
      const db = this.dirs.get(b)!;
      return da.level - db.level || angle(da.direction, dir) - angle(db.direction, dir);
    });
  }
  want(id: number): void {
    const e = this.entries.get(id);
    if (!e || e.state === "failed") this.entries.set(id, { id, state: "queued", level: this.dirs.get(id)?.level ?? 0, bytes: 0, lastUsed: this.clock++ });
  }
  /** Queued views to start, given `dir`. The visible view starts at once, even beyond the
   * in-flight limit, and goes alone: while it is fetched, or `arriving` (the page still awaits
   * more of its data, e.g. its splines after its MM-PRI), no other view starts, so that it has
   * the link to itself. Then the others start, within the limit. */
  next(dir: number[], arriving = false): number[] {
    const vis = this.entries.get(this.visible);
    const start: number[] = [];
    if (vis?.state === "queued") start.push(vis.id);
    else if (this.idleFor(arriving)) {
      const inFlight = [...this.entries.values()].filter((e) => e.state === "fetching").length;
      const queued = [...this.entries.values()].filter((e) => e.state === "queued").map((e) => e.id);
      start.push(...this.rank(dir, queued).slice(0, Math.max(0, this.opts.maxInFlight - inFlight)));
    }
    for (const id of start) this.entries.get(id)!.state = "fetching";
    return start;
  }
  /** Whether views other than the visible one may be fetched now (see `next`). */
  idleFor(arriving = false): boolean {
    const vis = this.entries.get(this.visible);
    return !arriving && vis?.state !== "fetching" && vis?.state !== "queued";
  }
  done(id: number, data: T, bytes: number): void {
    const e = this.entries.get(id) ?? { id, state: "decoded" as State, level: this.dirs.get(id)?.level ?? 0, bytes: 0, lastUsed: 0 };
    Object.assign(e, { state: "decoded", data, bytes, lastUsed: this.clock++ });
    this.entries.set(id, e);
  }
  /** A fetch given up (a prefetch the visible view needed the link of): queued again. */
  requeue(id: number): void {
    const e = this.entries.get(id);
    if (e?.state === "fetching") e.state = "queued";
  }
  failed(id: number, error: string): void {
    const e = this.entries.get(id);
    if (e) Object.assign(e, { state: "failed", error });
  }
  shown(id: number): void {
    const e = this.entries.get(id);
    if (e && e.data !== undefined) {
      e.state = "on_gpu";
      e.lastUsed = this.clock++;
    }
    this.visible = id;
  }
  get(id: number): T | undefined {
    return this.entries.get(id)?.data;
  }
  usedBytes(): number {
    let b = 0;
    for (const e of this.entries.values()) b += e.bytes;
    return b;
  }
  /** Evict until within budget; returns the evicted ids. The visible view stays. */
  evict(dir: number[]): number[] {
    const out: number[] = [];
    const held = () => [...this.entries.values()].filter((e) => e.data !== undefined && e.id !== this.visible);
    while (this.usedBytes() > this.opts.cpuBudgetBytes) {
      const c = held();
      if (c.length === 0) break;
      c.sort((a, b) => {
        const tier = (e: Entry<T>) => (e.state === "on_gpu" ? 1 : 0); // recent (shown) views outrank prefetched ones
        return (
          tier(a) - tier(b) ||
          angle(this.dirs.get(b.id)!.direction, dir) - angle(this.dirs.get(a.id)!.direction, dir) ||
          a.lastUsed - b.lastUsed
        );
      });
      const v = c[0];
      this.entries.delete(v.id);
      out.push(v.id);
    }
    return out;
  }
}
