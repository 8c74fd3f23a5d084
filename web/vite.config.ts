// The viewer is a static bundle (web/dist) that `telemesh serve --web web/dist` serves; it opens the relay's
// WebSocket on the page's own host. Relative asset paths let any static server host it.
import { defineConfig } from "vitest/config";

export default defineConfig({
  base: "./",
  build: { outDir: "dist", target: "es2022", chunkSizeWarningLimit: 2048 },
  worker: { format: "es" },
  test: { include: ["test/**/*.test.ts"], environment: "node", testTimeout: 20000 },
});
