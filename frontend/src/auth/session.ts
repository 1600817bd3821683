// Who the browser is signed in as, for the whole app: asked of GET /api/auth/me at start
// and again whenever an API call answers 401 (client.ts's onUnauthorized) or a WebSocket's
// handshake is refused. While nobody is signed in the app shows the sign-in page in place
// of the page asked for, and that page once signed in.
import { ApiError, errorMessage, onUnauthorized } from "../api/client";
import { getMe, signIn as postSignIn, signOut as postSignOut } from "../api/access";
import type { Me, Role } from "../api/types";
import { socketRefusal } from "./roles";

export type Mode = Me["mode"];

export type AuthState =
  | { kind: "checking" }
  /** /api/auth/me gave no answer (server down) or an error: asked again every RETRY_MS. */
  | { kind: "unreachable"; reason: string }
  /** `ended`: this browser was signed in, and is no longer (signed out elsewhere, expired). */
  | { kind: "signed_out"; mode: Mode; ended: boolean }
  | { kind: "signed_in"; me: Me };

export const RETRY_MS = 3000;

type Listener = (state: AuthState) => void;

export class AuthStore {
  private state: AuthState = { kind: "checking" };
  private readonly listeners = new Set<Listener>();
  private inFlight: Promise<Me | null> | null = null;
  private retryTimer: ReturnType<typeof setTimeout> | null = null;

  constructor(private readonly fetchMe: () => Promise<Me> = getMe) {}

  getState(): AuthState {
    return this.state;
  }

  /** The signed-in Me, or null. */
  get me(): Me | null {
    return this.state.kind === "signed_in" ? this.state.me : null;
  }

  subscribe(listener: Listener): () => void {
    this.listeners.add(listener);
    return () => this.listeners.delete(listener);
  }

  /**
   * Ask the server who this browser is (one request however many callers ask at once);
   * null when it could not be reached.
   */
  refresh(): Promise<Me | null> {
    if (this.inFlight) return this.inFlight;
    if (this.retryTimer !== null) clearTimeout(this.retryTimer);
    this.retryTimer = null;
    this.inFlight = this.fetchMe()
      .then((me) => {
        this.accept(me);
        return me;
      })
      .catch((error: unknown) => {
        // Known already: keep what we knew (a blip must not sign the page out); unknown: say so and retry.
        if (this.state.kind === "checking" || this.state.kind === "unreachable") {
          const reason = error instanceof ApiError ? error.message : errorMessage(error);
          this.set({ kind: "unreachable", reason });
          this.retryTimer = setTimeout(() => void this.refresh(), RETRY_MS);
        }
        return null;
      })
      .finally(() => {
        this.inFlight = null;
      });
    return this.inFlight;
  }

  /** Take the server's answer (from /api/auth/me or a sign-in). */
  accept(me: Me): void {
    if (me.signed_in) {
      this.set({ kind: "signed_in", me });
    } else {
      this.set({ kind: "signed_out", mode: me.mode, ended: this.state.kind === "signed_in" || (this.state.kind === "signed_out" && this.state.ended) });
    }
  }

  /** After a sign-out this browser asked for: not "ended" (nothing to explain). */
  signedOut(mode: Mode): void {
    this.set({ kind: "signed_out", mode, ended: false });
  }

  /**
   * For a WebSocket that closed before it opened: ask who we are, and say why it was
   * refused ("not signed in", a role too low) or null when that does not explain it.
   */
  async socketRefusal(needed: Role): Promise<string | null> {
    return socketRefusal(await this.refresh(), needed);
  }

  private set(state: AuthState): void {
    this.state = state;
    this.listeners.forEach((listener) => listener(state));
  }
}

/** The app's one auth store; any 401 makes it ask the server again. */
export const auth = new AuthStore();
onUnauthorized(() => void auth.refresh());

/** Sign in with a name and password: the server sets the session cookie. */
export async function signInWithPassword(name: string, password: string): Promise<Me> {
  const me = await postSignIn(name, password);
  auth.accept(me);
  return me;
}

/** Sign this browser out (the server ends the session and clears the cookie). */
export async function signOutHere(): Promise<void> {
  const mode = auth.me?.mode ?? "local";
  await postSignOut();
  auth.signedOut(mode);
}
