import { describe, expect, it } from "vitest";
import { ROUTES, parseRoute, routeHref, routeQuery } from "./router";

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

  it("knows Train, Policies and Robot, in the nav's order", () => {
    expect(ROUTES).toEqual(["capture", "library", "train", "policies", "robot", "3d"]);
    expect(parseRoute("#/robot")).toBe("robot");
    expect(parseRoute("#/train")).toBe("train");
    expect(parseRoute("#/policies?policy=4")).toBe("policies");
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
