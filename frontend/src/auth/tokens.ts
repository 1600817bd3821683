// What the Access page shows about API tokens and the forms it checks before asking.
import type { ApiToken, ApiTokenCreate, Role } from "../api/types";

export type TokenState = "active" | "revoked" | "expired";

/** The longest a token lives (app/accounts/store.py TOKEN_MAX_DAYS) and its default. */
export const TOKEN_MAX_DAYS = 3650;
export const TOKEN_DEFAULT_DAYS = 90;
/** The shortest password the studio takes (PASSWORD_MIN_LENGTH). */
export const PASSWORD_MIN_LENGTH = 8;

/** A token's state now: revoked wins over expired (it was stopped on purpose). */
export function tokenState(token: Pick<ApiToken, "revoked_at" | "expires_at">, nowMs: number): TokenState {
  if (token.revoked_at !== null) return "revoked";
  if (token.expires_at !== null && Date.parse(token.expires_at) <= nowMs) return "expired";
  return "active";
}

/** The request for a new token, or why the form cannot be sent. */
export function tokenRequest(name: string, role: Role, days: string): { ok: true; body: ApiTokenCreate } | { ok: false; error: string } {
  const trimmed = name.trim();
  if (trimmed === "") return { ok: false, error: "give the token a name (what it is for: ci, nightly-export)" };
  const expires = Number(days);
  if (days.trim() === "" || !Number.isFinite(expires) || expires <= 0 || expires > TOKEN_MAX_DAYS) {
    return { ok: false, error: `it expires in more than 0 and at most ${TOKEN_MAX_DAYS} days` };
  }
  return { ok: true, body: { name: trimmed, role, expires_in_days: expires } };
}

/** Why a new user's password is refused before asking, or null. */
export function passwordProblem(password: string): string | null {
  return password.length < PASSWORD_MIN_LENGTH ? `a password needs at least ${PASSWORD_MIN_LENGTH} characters` : null;
}

/** How a script uses a token: the command shown with a new one. */
export function tokenExample(token: string, origin: string): string {
  return `curl -H "Authorization: Bearer ${token}" ${origin}/api/demos`;
}
