import { describe, expect, it } from "vitest";
import { NAV_ROUTES, ROUTES, afterSignIn, parseRoute, routeHref, routeQuery, signInHref } from "./router";

describe("parseRoute", () => {
  it("reads the page from the hash, Capture by default", () => {
    expect(parseRoute("")).toBe("capture");
    expect(parseRoute("#/")).toBe("capture");
    expect(parseRoute("#/library")).toBe("library");
    expect(parseRoute("#/3d")).toBe("3d");
    expect(parseRoute("#/library?x=1")).toBe("library");
    expect(parseRoute("#library")).toBe("library");
    expect(parseRoute("#/nope")).toBe("capture");
    expect(routeHref("3d")).toBe("#/3d");
  });

  it("knows Train, Policies, Robot and Access, in the nav's order", () => {
    expect(NAV_ROUTES).toEqual(["capture", "library", "train", "policies", "robot", "3d", "access"]);
    expect(parseRoute("#/robot")).toBe("robot");
    expect(parseRoute("#/train")).toBe("train");
    expect(parseRoute("#/policies?policy=4")).toBe("policies");
    expect(parseRoute("#/access")).toBe("access");
    expect(parseRoute("#/account")).toBe("account");
    expect(NAV_ROUTES).not.toContain("account"); // the nav's user name links to it
  });

  it("knows the sign-in page, which is no tab", () => {
    expect(ROUTES).toContain("signin");
    expect(NAV_ROUTES).not.toContain("signin");
    // Where a used sign-in link sends the browser (app/api/routes/auth.py).
    expect(parseRoute("#/signin?link=invalid")).toBe("signin");
    expect(routeQuery("#/signin?link=invalid").get("link")).toBe("invalid");
  });
});

describe("routeQuery / routeHref with a query", () => {
  it("round-trips a link's parameters", () => {
    const href = routeHref("policies", { policy: 12 });
    expect(href).toBe("#/policies?policy=12");
    expect(routeQuery(href).get("policy")).toBe("12");
    expect(routeQuery("#/policies").get("policy")).toBeNull();
  });
});

describe("signing in comes back to the page asked for", () => {
  it("stays on a page that was asked for (the sign-in page was shown in its place)", () => {
    expect(afterSignIn("#/library?tag=x")).toBeNull();
    expect(afterSignIn("#/access")).toBeNull();
  });

  it("goes from the sign-in page to its next page, or the default one", () => {
    expect(signInHref("train")).toBe("#/signin?next=train");
    expect(afterSignIn(signInHref("train"))).toBe("#/train");
    expect(afterSignIn("#/signin")).toBe("#/capture");
    expect(afterSignIn("#/signin?link=invalid")).toBe("#/capture");
    expect(afterSignIn("#/signin?next=nope")).toBe("#/capture");
    expect(afterSignIn("#/signin?next=signin")).toBe("#/capture");
    expect(signInHref("signin")).toBe("#/signin");
    expect(signInHref()).toBe("#/signin");
  });
});
