// A hash router: the server serves one index.html at `/`, so `#/library` needs no
// server-side routes.
export const ROUTES = ["capture", "library", "3d"] as const;
export type Route = (typeof ROUTES)[number];

export const ROUTE_LABELS: Record<Route, string> = { capture: "Capture", library: "Library", "3d": "3D" };

/** "#/library?x" → "library"; anything unknown → "capture" (the default page). */
export function parseRoute(hash: string): Route {
  const name = hash.replace(/^#\/?/, "").split(/[/?]/)[0] ?? "";
  return (ROUTES as readonly string[]).includes(name) ? (name as Route) : "capture";
}

export function routeHref(route: Route): string {
  return `#/${route}`;
}

export function navigate(route: Route): void {
  location.hash = routeHref(route);
}
