// A fetch worker, from its own file (the page served by `pixelray serve`; vite.widget.config.ts
// puts spawn.embed.ts in its place for the notebook's single-file build).
export const spawnFetchWorker = () => new Worker(new URL("./fetch.worker.ts", import.meta.url), { type: "module" });
