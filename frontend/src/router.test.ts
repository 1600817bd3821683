import { describe, expect, it } from "vitest";
import { parseRoute, routeHref } from "./router";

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
});
