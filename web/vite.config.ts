import { resolve } from "node:path";
import { defineConfig } from "vite";

// Two pages: the app and the shader-test harness (test/browser_test.mjs drives it).
export default defineConfig({
  base: "/",
  build: {
    outDir: "dist",
    emptyOutDir: true,
    rollupOptions: { input: { index: resolve(__dirname, "index.html"), harness: resolve(__dirname, "harness.html") } },
  },
  worker: { format: "es" },
  test: { include: ["src/**/*.spec.ts"] },
});
