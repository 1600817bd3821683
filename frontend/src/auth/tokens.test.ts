import { describe, expect, it } from "vitest";
import { TOKEN_MAX_DAYS, passwordProblem, tokenExample, tokenRequest, tokenState } from "./tokens";

const NOW = Date.parse("2026-03-01T12:00:00Z");

describe("tokenState", () => {
  it("is active, expired or revoked (revoked first)", () => {
    expect(tokenState({ revoked_at: null, expires_at: "2026-06-01T00:00:00Z" }, NOW)).toBe("active");
    expect(tokenState({ revoked_at: null, expires_at: null }, NOW)).toBe("active");
    expect(tokenState({ revoked_at: null, expires_at: "2026-02-01T00:00:00Z" }, NOW)).toBe("expired");
    expect(tokenState({ revoked_at: "2026-01-01T00:00:00Z", expires_at: "2026-02-01T00:00:00Z" }, NOW)).toBe("revoked");
  });
});

describe("tokenRequest", () => {
  it("builds the request, or says what is wrong", () => {
    expect(tokenRequest(" ci ", "operator", "30")).toEqual({ ok: true, body: { name: "ci", role: "operator", expires_in_days: 30 } });
    expect(tokenRequest("", "viewer", "30")).toMatchObject({ ok: false });
    for (const days of ["0", "-1", "", "x", String(TOKEN_MAX_DAYS + 1), "Infinity"]) {
      expect(tokenRequest("ci", "viewer", days)).toMatchObject({ ok: false });
    }
  });
});

describe("passwords and the example command", () => {
  it("needs 8 characters; shows the Bearer header", () => {
    expect(passwordProblem("short")).toMatch(/at least 8/);
    expect(passwordProblem("long enough")).toBeNull();
    expect(tokenExample("dolly_abc", "http://127.0.0.1:8000")).toBe('curl -H "Authorization: Bearer dolly_abc" http://127.0.0.1:8000/api/demos');
  });
});
