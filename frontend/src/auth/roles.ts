// What each role may do, as the server decides it (app/accounts/principal.py,
// app/security/guard.py): viewer reads; operator also records, curates, trains and e-stops;
// admin also runs the robots, the API tokens and the users. The UI hides or disables what
// the signed-in role cannot use, and says why; the server refuses it anyway (403).
import type { Me, Role } from "../api/types";

export const ROLES: readonly Role[] = ["viewer", "operator", "admin"];

export const ROLE_HELP: Record<Role, string> = {
  viewer: "reads: browse demos, jobs, policies, robots, watch live feeds",
  operator: "also records, curates, trains and e-stops a robot",
  admin: "also registers, deploys and runs robots, and manages API tokens and users",
};

/** True when `role` can do what needs `needed` (each role can do what the one before can). */
export function roleAllows(role: Role | null | undefined, needed: Role): boolean {
  return role != null && ROLES.indexOf(role) >= ROLES.indexOf(needed);
}

/** Why `me` cannot do what needs `needed`, for a tooltip; null when it can. */
export function whyNot(me: Me | null, needed: Role): string | null {
  if (!me || !me.signed_in) return "not signed in";
  if (roleAllows(me.role, needed)) return null;
  return `needs the ${needed} role (${me.name ?? "you"} is ${me.role ?? "no role"})`;
}

/**
 * What to say when a WebSocket's handshake was refused (it closed without opening), given
 * who the server now says this browser is: "not signed in", a role too low, or null when
 * neither explains it (the server was away, or refused for another reason: retry).
 */
export function socketRefusal(me: Me | null, needed: Role): string | null {
  if (me === null) return null;
  if (!me.signed_in) return "not signed in";
  return roleAllows(me.role, needed) ? null : `the ${needed} role is needed (${me.name ?? "you"} is ${me.role ?? "no role"})`;
}

/** How the nav names who is signed in. */
export function signedInAs(me: Me): string {
  if (me.via === "token") return me.name ?? "an API token";
  if (me.name === "local") return "local user";
  return me.name ?? "?";
}
