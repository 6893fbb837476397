import { defineConfig } from "vitest/config";

// The client is served by `ekonte serve` from `web/dist`; `npm run dev` proxies the API to a
// server on 127.0.0.1:8080 for working on the client alone.
export default defineConfig({
  build: { outDir: "dist", sourcemap: true, chunkSizeWarningLimit: 1200 },
  server: {
    proxy: { "/api": { target: "http://127.0.0.1:8080", ws: true } },
  },
  test: { include: ["src/**/*.test.ts"], environment: "node" },
});
