import { useEffect, useState } from "preact/hooks";
import type { Me, Role } from "../api/types";
import { whyNot } from "./roles";
import { type AuthState, auth } from "./session";

/** The app's sign-in state, re-rendering on each change. */
export function useAuth(): AuthState {
  const [state, setState] = useState<AuthState>(() => auth.getState());
  useEffect(() => {
    setState(auth.getState());
    return auth.subscribe(setState);
  }, []);
  return state;
}

/** Who is signed in (null when nobody). */
export function useMe(): Me | null {
  const state = useAuth();
  return state.kind === "signed_in" ? state.me : null;
}

/**
 * Why the signed-in user cannot do what needs `needed` (a tooltip: "needs the admin role
 * (bob is operator)"), or null when they can. Controls use it as `disabled` and `title`.
 */
export function useBlocked(needed: Role): string | null {
  return whyNot(useMe(), needed);
}
