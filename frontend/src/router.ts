// A hash router: the server serves one index.html at `/`, so `#/library` needs no
// server-side routes.
export const ROUTES = ["capture", "library", "train", "policies", "robot", "3d"] as const;
export type Route = (typeof ROUTES)[number];

export const ROUTE_LABELS: Record<Route, string> = {
  capture: "Capture",
  library: "Library",
  train: "Train",
  policies: "Policies",
  robot: "Robot",
  "3d": "3D",
};

/** "#/library?x" → "library"; anything unknown → "capture" (the default page). */
export function parseRoute(hash: string): Route {
  const name = hash.replace(/^#\/?/, "").split(/[/?]/)[0] ?? "";
  return (ROUTES as readonly string[]).includes(name) ? (name as Route) : "capture";
}

/** The query of a hash route: "#/policies?policy=5" → policy=5 (links between pages). */
export function routeQuery(hash: string): URLSearchParams {
  const at = hash.indexOf("?");
  return new URLSearchParams(at < 0 ? "" : hash.slice(at + 1));
}

export function routeHref(route: Route, query?: Record<string, string | number>): string {
  if (!query) return `#/${route}`;
  const params = new URLSearchParams(Object.entries(query).map(([k, v]) => [k, String(v)]));
  return `#/${route}?${params.toString()}`;
}

export function navigate(route: Route): void {
  location.hash = routeHref(route);
}
