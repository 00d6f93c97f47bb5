// The names and defaults every language shares, from the Rust core (crates/pixelray-core/src/registry.rs):
// `make goldens` writes registry.json from `pixelray._core.registry()`, and a test fails when it is stale
// or when a file lists modes, simplifiers or defaults by hand.
import registry from "./registry.json";

export const REGISTRY = registry;
export const MODE_NAMES: readonly string[] = registry.modes.map((m) => m.name);
/** Modes that read the MM-PRI, and those that read the LS-PRI. */
export const MM_MODE_NAMES: readonly string[] = registry.modes.filter((m) => m.reads === "mm").map((m) => m.name);
export const LS_MODE_NAMES: readonly string[] = registry.modes.filter((m) => m.reads === "ls").map((m) => m.name);
/** A render's defaults by option name (lmip_threshold, depth_kind, ...). */
export const RENDER_DEFAULTS = registry.defaults.render;

/** `names` (a renderer's own modes, one shader each) ordered as the registry lists them; an error
 *  where they are not exactly the registry's. */
export function registryOrder<T extends string>(names: readonly T[], registered: readonly string[], what: string): readonly T[] {
  const mine = new Set<string>(names);
  if (mine.size !== registered.length || registered.some((n) => !mine.has(n)))
    throw new Error(`${what}: the renderer has ${[...mine].join(", ")}; the registry lists ${registered.join(", ")}`);
  return registered as readonly T[];
}
