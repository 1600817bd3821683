import { afterEach, beforeEach, describe, expect, it, vi } from "vitest";
import type { Me } from "../api/types";
import { AuthStore, RETRY_MS } from "./session";

const SIGNED_OUT: Me = { mode: "accounts", signed_in: false, name: null, role: null, via: null };
const BOB: Me = { mode: "accounts", signed_in: true, name: "bob", role: "viewer", via: "session" };

beforeEach(() => vi.useFakeTimers());
afterEach(() => {
  vi.useRealTimers();
  vi.unstubAllGlobals();
  vi.resetModules();
});

describe("AuthStore", () => {
  it("checks first, then knows who is signed in", async () => {
    const store = new AuthStore(async () => BOB);
    expect(store.getState()).toEqual({ kind: "checking" });
    await store.refresh();
    expect(store.getState()).toEqual({ kind: "signed_in", me: BOB });
    expect(store.me).toEqual(BOB);
  });

  it("says the session ended when a signed-in browser is signed out by the server", async () => {
    let answer = BOB;
    const store = new AuthStore(async () => answer);
    await store.refresh();
    answer = SIGNED_OUT;
    await store.refresh();
    expect(store.getState()).toEqual({ kind: "signed_out", mode: "accounts", ended: true });
    // Signing out on purpose ends nothing unexpected.
    store.signedOut("accounts");
    expect(store.getState()).toEqual({ kind: "signed_out", mode: "accounts", ended: false });
  });

  it("asks the server once however many callers ask at once", async () => {
    const fetchMe = vi.fn(async () => SIGNED_OUT);
    const store = new AuthStore(fetchMe);
    const answers = await Promise.all([store.refresh(), store.refresh(), store.refresh()]);
    expect(fetchMe).toHaveBeenCalledTimes(1);
    expect(answers).toEqual([SIGNED_OUT, SIGNED_OUT, SIGNED_OUT]);
    expect(store.getState()).toEqual({ kind: "signed_out", mode: "accounts", ended: false });
  });

  it("says unreachable and retries when nothing is known; keeps what it knew otherwise", async () => {
    let up = false;
    const store = new AuthStore(async () => {
      if (!up) throw new Error("Failed to fetch");
      return BOB;
    });
    expect(await store.refresh()).toBeNull();
    expect(store.getState()).toMatchObject({ kind: "unreachable" });
    up = true;
    await vi.advanceTimersByTimeAsync(RETRY_MS);
    expect(store.getState()).toEqual({ kind: "signed_in", me: BOB });
    up = false;
    expect(await store.refresh()).toBeNull();
    expect(store.getState()).toEqual({ kind: "signed_in", me: BOB }); // a blip does not sign the page out
  });

  it("explains a refused WebSocket by asking who we are", async () => {
    let answer = SIGNED_OUT;
    const store = new AuthStore(async () => answer);
    expect(await store.socketRefusal("operator")).toBe("not signed in");
    answer = BOB;
    expect(await store.socketRefusal("operator")).toBe("the operator role is needed (bob is viewer)");
    expect(await store.socketRefusal("viewer")).toBeNull();
  });
});

describe("a 401 from any API call", () => {
  /** The app's client and auth store with fetch answering `answer` for each path. */
  async function appWith(answer: (path: string) => Response) {
    const seen: string[] = [];
    vi.stubGlobal(
      "fetch",
      vi.fn(async (request: Request) => {
        const path = new URL(request.url).pathname;
        seen.push(`${request.method} ${path}`);
        return answer(path);
      }),
    );
    const client = await import("../api/client");
    const session = await import("./session");
    const library = await import("../api/library");
    return { client, session, library, seen };
  }
  const json = (body: unknown, status = 200) => new Response(JSON.stringify(body), { status, headers: { "content-type": "application/json" } });

  it("makes the app ask who is signed in, and show the sign-in page", async () => {
    let me: Me = BOB;
    const { client, session, seen } = await appWith((path) =>
      path === "/api/auth/me" ? json(me) : json({ detail: "sign in, or send an API token" }, 401),
    );
    await session.auth.refresh();
    expect(session.auth.getState().kind).toBe("signed_in");
    me = SIGNED_OUT; // the session expired on the server
    const error = await client.listDemos({}).catch((e: unknown) => e);
    expect(error).toMatchObject({ status: 401, message: "sign in, or send an API token" });
    await vi.waitFor(() => expect(session.auth.getState()).toEqual({ kind: "signed_out", mode: "accounts", ended: true }));
    expect(seen.filter((s) => s === "GET /api/auth/me")).toHaveLength(2);
  });

  it("but a wrong password is the sign-in's own answer", async () => {
    const { session, seen } = await appWith((path) =>
      path === "/api/auth/login" ? json({ detail: "wrong name or password" }, 401) : json(SIGNED_OUT),
    );
    await expect(session.signInWithPassword("bob", "nope")).rejects.toMatchObject({ status: 401, message: "wrong name or password" });
    expect(seen).toEqual(["POST /api/auth/login"]);
  });

  it("signing in and out updates the store", async () => {
    const { session, seen } = await appWith((path) => (path === "/api/auth/logout" ? new Response(null, { status: 204 }) : json(BOB)));
    await session.signInWithPassword("bob", "right password");
    expect(session.auth.getState()).toEqual({ kind: "signed_in", me: BOB });
    await session.signOutHere();
    expect(session.auth.getState()).toEqual({ kind: "signed_out", mode: "accounts", ended: false });
    expect(seen).toEqual(["POST /api/auth/login", "POST /api/auth/logout"]);
  });
});
