import { afterEach, describe, expect, it, vi } from "vitest";

afterEach(() => {
  vi.unstubAllGlobals();
  vi.resetModules();
});

/** The client module with fetch replaced (openapi-fetch takes fetch when the client is made). */
async function clientWith(fetch: (request: Request) => Promise<Response>) {
  vi.stubGlobal("fetch", vi.fn(fetch));
  return import("./client");
}

describe("listDemos", () => {
  it("asks GET /api/demos with repeated tag params and answers the list", async () => {
    const seen: string[] = [];
    const client = await clientWith(async (request) => {
      seen.push(request.url);
      return new Response(JSON.stringify({ items: [], total: 0 }), { headers: { "content-type": "application/json" } });
    });
    const result = await client.listDemos({ tag: ["a", "b"], task: "base", sort: "-created_at", limit: 50, offset: 0 });
    expect(result).toEqual({ items: [], total: 0 });
    const url = new URL(seen[0]!);
    expect(url.pathname).toBe("/api/demos");
    expect(url.search).toBe("?tag=a&tag=b&task=base&sort=-created_at&limit=50&offset=0");
  });

  it("throws an ApiError with FastAPI's detail", async () => {
    const client = await clientWith(
      async () =>
        new Response(JSON.stringify({ detail: [{ loc: ["query", "limit"], msg: "too big" }] }), {
          status: 422,
          headers: { "content-type": "application/json" },
        }),
    );
    await expect(client.listDemos({ limit: 999 })).rejects.toMatchObject({ status: 422, message: "query.limit: too big" });
  });

  it("says unreachable when fetch itself fails", async () => {
    const client = await clientWith(async () => {
      throw new TypeError("Failed to fetch");
    });
    const error = await client.listDemos({}).catch((e: unknown) => e);
    expect(error).toBeInstanceOf(client.ApiError);
    expect((error as InstanceType<typeof client.ApiError>).unreachable).toBe(true);
  });
});

describe("401 answers", () => {
  it("tell every onUnauthorized listener, unless the call owns its 401", async () => {
    const client = await clientWith(
      async () => new Response(JSON.stringify({ detail: "sign in" }), { status: 401, headers: { "content-type": "application/json" } }),
    );
    const heard: string[] = [];
    const stop = client.onUnauthorized((detail) => heard.push(detail));
    await expect(client.listDemos({})).rejects.toMatchObject({ status: 401 });
    await expect(client.call(client.api.GET("/api/demos"), { ownUnauthorized: true })).rejects.toMatchObject({ status: 401 });
    expect(heard).toEqual(["sign in"]);
    stop();
    await expect(client.listDemos({})).rejects.toMatchObject({ status: 401 });
    expect(heard).toHaveLength(1);
  });

  it("a 403 is no sign-in problem: nobody is told", async () => {
    const client = await clientWith(
      async () =>
        new Response(JSON.stringify({ detail: "this needs the operator role; bob is viewer" }), {
          status: 403,
          headers: { "content-type": "application/json" },
        }),
    );
    const heard: string[] = [];
    client.onUnauthorized((detail) => heard.push(detail));
    await expect(client.listDemos({})).rejects.toMatchObject({ status: 403, message: "this needs the operator role; bob is viewer" });
    expect(heard).toEqual([]);
  });
});

describe("describeError", () => {
  it("reads string and list details", async () => {
    const { describeError } = await import("./client");
    expect(describeError({ detail: "demo 9 not found" }, 404)).toBe("demo 9 not found");
    expect(describeError({ detail: [{ loc: ["body", "name"], msg: "required" }] }, 422)).toBe("body.name: required");
    expect(describeError(undefined, 500)).toBe("HTTP 500");
  });
});
