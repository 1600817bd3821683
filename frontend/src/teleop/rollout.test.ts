import { describe, expect, it } from "vitest";
import type { RecordingTelemetry, Telemetry } from "./protocol";
import { TAKEOVER_HINT, canRollOut, choosePolicy, policyOptionLabel, rolloutView, shareText } from "./rollout";

function telemetry(patch: Partial<Telemetry>, recording: Partial<RecordingTelemetry> = {}): Telemetry {
  return {
    driver: "policy",
    policy_id: 4,
    recording: {
      state: "recording",
      steps: 90,
      duration_s: 3,
      demo_id: 7,
      paused_reason: null,
      storage_error: null,
      intervention_steps: 0,
      ...recording,
    },
    ...patch,
  } as Telemetry;
}

const ONNX = { onnx: { file: "policy.onnx" }, contract: { file: "contract.json" } };

describe("rolloutView", () => {
  it("says the policy drives, and how to take over", () => {
    const view = rolloutView(telemetry({}));
    expect(view).toMatchObject({ policyId: 4, phase: "policy", label: "Policy driving", share: "you drove 0 of 90 steps" });
    expect(view?.hint).toBe(TAKEOVER_HINT);
  });

  it("says you drive from the step you take over, counting your steps", () => {
    const view = rolloutView(telemetry({ driver: "you" }, { steps: 120, intervention_steps: 25 }));
    expect(view).toMatchObject({ phase: "you", label: "You are driving", share: "you drove 25 of 120 steps", interventionSteps: 25 });
  });

  it("says nobody drives while the take is paused or over", () => {
    expect(rolloutView(telemetry({}, { state: "paused", paused_reason: "gamepad" }))?.label).toBe("Rollout paused");
    const over = rolloutView(telemetry({ driver: "you" }, { state: "stopped", intervention_steps: 30 }));
    expect(over).toMatchObject({ phase: "stopped", label: "Rollout over", share: "you drove 30 of 90 steps" });
    expect(over?.hint).toContain("save it or discard it");
  });

  it("shows nothing outside a rollout", () => {
    expect(rolloutView(telemetry({ policy_id: null, driver: "you" }))).toBeNull();
    expect(rolloutView(telemetry({}, { state: "idle" }))).toBeNull();
    expect(rolloutView(null)).toBeNull();
  });
});

describe("shareText", () => {
  it("counts steps in words", () => {
    expect(shareText(0, 0)).toBe("you drove 0 of 0 steps");
    expect(shareText(1, 1)).toBe("you drove 1 of 1 step");
  });
});

describe("the policy picker", () => {
  const framed = { id: 3, algo: "ppo", task: "full", metrics: { overall: { framed_rate: 0.95 } }, artifacts: ONNX };
  const unmeasured = { id: 5, algo: "bc", task: "base", metrics: {}, artifacts: ONNX };
  const unexported = { id: 6, algo: "gail", task: "base", metrics: {}, artifacts: {} };

  it("names each policy by id, algorithm, task and framed rate where measured", () => {
    expect(policyOptionLabel(framed)).toBe("3 · ppo · Full · framed 95%");
    expect(policyOptionLabel(unmeasured)).toBe("5 · bc · Base");
    expect(policyOptionLabel(unexported)).toBe("6 · gail · Base · no ONNX file yet");
  });

  it("runs only a policy with an exported ONNX file and its contract", () => {
    expect(canRollOut(framed)).toBe(true);
    expect(canRollOut(unexported)).toBe(false);
    expect(canRollOut({ artifacts: { onnx: {} } })).toBe(false);
  });

  it("keeps the chosen policy while it can run, else picks the first that can", () => {
    expect(choosePolicy([unexported, framed, unmeasured], null)).toBe(3);
    expect(choosePolicy([unexported, framed, unmeasured], 5)).toBe(5);
    expect(choosePolicy([unexported, framed], 5)).toBe(3);
    expect(choosePolicy([unexported, framed], 6)).toBe(3);
    expect(choosePolicy([unexported], null)).toBeNull();
    expect(choosePolicy([], 3)).toBeNull();
  });
});
