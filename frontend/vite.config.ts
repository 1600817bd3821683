import preact from "@preact/preset-vite";
import { defineConfig } from "vitest/config";

// The built app is served by the FastAPI server at `/` (same origin as /api and
// /ws/teleop). In `npm run dev` / `npm run preview` Vite proxies both to a local
// `dolly serve` (override with DOLLY_API, e.g. DOLLY_API=http://127.0.0.1:8123).
const api = process.env.DOLLY_API ?? "http://127.0.0.1:8000";

// The studio takes changes and WebSockets only from its own origin (app/security/guard.py).
// A page of this dev server is the studio's UI, so its Origin is rewritten to the
// studio's; any other page's Origin goes through as it came, and is refused.
interface ProxyEvents {
  on(event: string, listener: (...args: never[]) => void): void;
}
interface ForwardedRequest {
  setHeader(name: string, value: string): void;
}
interface IncomingRequest {
  headers: Record<string, string | string[] | undefined>;
}
function asTheStudio(proxyRequest: ForwardedRequest, request: IncomingRequest): void {
  const { origin, host } = request.headers;
  if (typeof origin === "string" && typeof host === "string" && origin === `http://${host}`) {
    proxyRequest.setHeader("origin", api);
  }
}
function configure(proxy: ProxyEvents): void {
  proxy.on("proxyReq", asTheStudio);
  proxy.on("proxyReqWs", asTheStudio);
}
const proxy = {
  "/api": { target: api, changeOrigin: true, configure },
  "/ws": { target: api, ws: true, changeOrigin: true, configure },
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
