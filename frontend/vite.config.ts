import preact from "@preact/preset-vite";
import { defineConfig } from "vitest/config";

// The built app is served by the FastAPI server at `/` (same origin as /api and
// /ws/teleop). In `npm run dev` / `npm run preview` Vite proxies both to a local
// `dolly serve` (override with DOLLY_API, e.g. DOLLY_API=http://127.0.0.1:8123).
const api = process.env.DOLLY_API ?? "http://127.0.0.1:8000";
const proxy = {
  "/api": { target: api, changeOrigin: true },
  "/ws": { target: api, ws: true, changeOrigin: true },
};

export default defineConfig({
  plugins: [preact()],
  // Relative asset URLs, so the bundle works wherever the server mounts dist/.
  base: "./",
  build: { outDir: "dist", emptyOutDir: true, sourcemap: true },
  server: { proxy },
  preview: { proxy },
  test: {
    include: ["src/**/*.test.ts"],
    environment: "node",
  },
});
