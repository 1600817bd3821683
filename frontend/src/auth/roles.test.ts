import { describe, expect, it } from "vitest";
import type { Me } from "../api/types";
import { ROLES, roleAllows, signedInAs, socketRefusal, whyNot } from "./roles";

const me = (role: Me["role"], name = "bob", via: Me["via"] = "session"): Me => ({ mode: "accounts", signed_in: true, name, role, via });
const NOBODY: Me = { mode: "local", signed_in: false, name: null, role: null, via: null };

describe("roles", () => {
  it("rank viewer < operator < admin, each allowing what the one before does", () => {
    expect(ROLES).toEqual(["viewer", "operator", "admin"]);
    expect(roleAllows("admin", "operator")).toBe(true);
    expect(roleAllows("operator", "operator")).toBe(true);
    expect(roleAllows("viewer", "operator")).toBe(false);
    expect(roleAllows(null, "viewer")).toBe(false);
  });

  it("say why a control is disabled, in the server's words", () => {
    expect(whyNot(me("viewer"), "operator")).toBe("needs the operator role (bob is viewer)");
    expect(whyNot(me("admin"), "operator")).toBeNull();
    expect(whyNot(NOBODY, "viewer")).toBe("not signed in");
    expect(whyNot(null, "viewer")).toBe("not signed in");
  });

  it("explain a refused WebSocket only when who we are explains it", () => {
    expect(socketRefusal(NOBODY, "viewer")).toBe("not signed in");
    expect(socketRefusal(me("viewer"), "operator")).toBe("the operator role is needed (bob is viewer)");
    expect(socketRefusal(me("operator"), "operator")).toBeNull(); // something else: retry
    expect(socketRefusal(null, "operator")).toBeNull(); // the server did not answer: retry
  });

  it("name who is signed in", () => {
    expect(signedInAs(me("admin", "local"))).toBe("local user");
    expect(signedInAs(me("operator", "token:ci", "token"))).toBe("token:ci");
    expect(signedInAs(me("viewer"))).toBe("bob");
  });
});
