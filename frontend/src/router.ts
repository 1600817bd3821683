// A hash router: the server serves one index.html at `/`, so `#/library` needs no
// server-side routes.
export const ROUTES = ["capture", "library", "train", "policies", "robot", "3d", "access", "account", "signin"] as const;
export type Route = (typeof ROUTES)[number];

/** The nav's tabs, in order (Access only for admins: the Nav filters it). The account page
 * is the nav's user name; the sign-in page is no tab. */
export const NAV_ROUTES: readonly Route[] = ["capture", "library", "train", "policies", "robot", "3d", "access"];

export const ROUTE_LABELS: Record<Route, string> = {
  capture: "Capture",
  library: "Library",
  train: "Train",
  policies: "Policies",
  robot: "Robot",
  "3d": "3D",
  access: "Access",
  account: "Your account",
  signin: "Sign in",
};

export const DEFAULT_ROUTE: Route = "capture";

/** "#/library?x" → "library"; anything unknown → "capture" (the default page). */
export function parseRoute(hash: string): Route {
  const name = hash.replace(/^#\/?/, "").split(/[/?]/)[0] ?? "";
  return (ROUTES as readonly string[]).includes(name) ? (name as Route) : DEFAULT_ROUTE;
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

/** The sign-in page, coming back to `from` once signed in (`#/signin?next=library`). */
export function signInHref(from?: Route): string {
  return from && from !== "signin" ? routeHref("signin", { next: from }) : routeHref("signin");
}

/**
 * Where to go once signed in, from the hash shown: the sign-in page itself goes to its
 * `next` page (the default page without one); any other page was asked for and is
 * shown as it is (null: stay).
 */
export function afterSignIn(hash: string): string | null {
  if (parseRoute(hash) !== "signin") return null;
  const next = routeQuery(hash).get("next");
  const route = next !== null ? parseRoute(`#/${next}`) : DEFAULT_ROUTE;
  return routeHref(route === "signin" ? DEFAULT_ROUTE : route);
}
