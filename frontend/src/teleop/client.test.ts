import { describe, expect, it } from "vitest";
import { errorNoticeText, storageProblemText } from "./client";
import { type RecordingTelemetry, parseServerMessage } from "./protocol";

const REASON = "could not write demos/demo-000007.partial.npz: [Errno 17] File exists: 'data/demos'";

function recording(patch: Partial<RecordingTelemetry>): RecordingTelemetry {
  return {
    state: "recording",
    steps: 60,
    duration_s: 2,
    demo_id: 7,
    paused_reason: null,
    storage_error: null,
    intervention_steps: 0,
    ...patch,
  };
}

describe("storageProblemText", () => {
  it("says the take is paused, why, and that nothing is lost, while it cannot be written", () => {
    const text = storageProblemText(recording({ state: "paused", paused_reason: "storage", storage_error: REASON }));
    expect(text).toBe(
      `The take is paused: saving it failed (${REASON}). Nothing recorded is lost; it resumes when the data folder can be written again.`,
    );
  });

  it("is gone as soon as the telemetry says the take records again", () => {
    expect(storageProblemText(recording({ state: "recording" }))).toBeNull();
    expect(storageProblemText(recording({ state: "idle", steps: 0, demo_id: null }))).toBeNull();
    expect(storageProblemText(null)).toBeNull();
  });

  it("leaves a gamepad pause to the gamepad banner", () => {
    expect(storageProblemText(recording({ state: "paused", paused_reason: "gamepad" }))).toBeNull();
  });

  it("says a stopped take is not written yet until a retry succeeds", () => {
    expect(storageProblemText(recording({ state: "stopped", storage_error: REASON }))).toContain(`not written yet: saving it failed (${REASON})`);
    expect(storageProblemText(recording({ state: "stopped" }))).toBeNull();
  });

  it("reads the fields from a parsed telemetry message", () => {
    const message = parseServerMessage(
      JSON.stringify({ type: "telemetry", recording: recording({ state: "paused", paused_reason: "storage", storage_error: REASON }) }),
    );
    expect(message?.type === "telemetry" && storageProblemText(message.recording)).toContain("The take is paused");
  });
});

describe("errorNoticeText", () => {
  it("leaves the flush and busy errors to their banners", () => {
    expect(errorNoticeText({ type: "error", message: "The take is paused: saving it failed (x).", about: "flush" })).toBeNull();
    expect(errorNoticeText({ type: "error", message: "studio busy", about: "connect" })).toBeNull();
  });

  it("shows a failed save and a failed step", () => {
    expect(errorNoticeText({ type: "error", message: "save failed: disk full", about: "save" })).toBe("Save failed: disk full");
    expect(errorNoticeText({ type: "error", message: "a control step failed: RuntimeError: boom", about: "tick" })).toBe(
      "a control step failed: RuntimeError: boom",
    );
    expect(errorNoticeText({ type: "error", message: "invalid message: axes", about: null })).toBe("invalid message: axes");
  });

  it("says a rollout the server refused could not run, and why", () => {
    expect(errorNoticeText({ type: "error", message: "policy 9 has no exported ONNX file to run", about: "rollout" })).toBe(
      "Could not run the policy: policy 9 has no exported ONNX file to run",
    );
  });
});
