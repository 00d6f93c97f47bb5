import { resolve } from "node:path";
import { defineConfig } from "vite";

// The notebook's viewer (python/pixelray/notebook.py), two single-file ES modules next to the
// page's build in the Python package (run after vite.config.ts, which empties the folder):
// - `--mode embed`: the client (src/main.ts) with its fetch worker inlined, for an iframe that
//   has no URL to load chunks or workers from (src/host.ts says how it reads the kernel);
// - `--mode widget`: the anywidget module (src/widget.ts) that writes that iframe.
// zarrita's own blosc, lz4 and zstd codecs (wasm, about 1.4 MB) load on demand in the page's
// build; a single file would carry them twice (page and worker) and a store never asks for them
// (the client registers its own zstd, src/worker/zstd.ts): here they are an error if asked.
const noCodec = {
  name: "pixelray-no-numcodecs",
  enforce: "pre" as const,
  resolveId: (id: string) => (/^numcodecs\/(blosc|lz4|zstd)$/.test(id) ? `\0no-codec:${id}` : null),
  load: (id: string) => {
    if (!id.startsWith("\0no-codec:")) return null;
    const msg = JSON.stringify(`${id.slice("\0no-codec:".length)} is not in the notebook's client`);
    return `export default { fromConfig() { throw new Error(${msg}); } };`;
  },
};

// The decoder pool's worker file that the inlined fetch worker references but never starts
// (src/worker/zstd.ts `poolSize`: none in this build): not written.
const singleFile = {
  name: "pixelray-single-file",
  generateBundle(_: unknown, bundle: Record<string, unknown>) {
    for (const k of Object.keys(bundle)) if (k.startsWith("assets/")) delete bundle[k];
  },
};

export default defineConfig(({ mode }) => ({
  plugins: [noCodec, singleFile],
  base: "./",
  resolve: {
    alias: mode === "embed" ? [{ find: /^\.\/worker\/spawn$/, replacement: resolve(__dirname, "src/worker/spawn.embed.ts") }] : [],
  },
  build: {
    outDir: "../python/pixelray/web/notebook",
    emptyOutDir: false,
    copyPublicDir: false,
    minify: "esbuild",
    lib: {
      entry: resolve(__dirname, mode === "embed" ? "src/main.ts" : "src/widget.ts"),
      formats: ["es"],
      fileName: () => (mode === "embed" ? "client.js" : "widget.js"),
    },
    rollupOptions: { output: { inlineDynamicImports: true } },
  },
  worker: { format: "es", plugins: () => [noCodec], rollupOptions: { output: { inlineDynamicImports: true } } },
}));
