// A policy rollout on the Capture page (docs/protocol.md, `rollout`): a registered policy
// drives a take and the operator takes over by holding the dead-man. In words here: who
// drives now, how much of the take the operator drove, and how a policy reads in the picker.
import type { Policy } from "../api/types";
import { framedText, metric } from "../training/policyMetrics";
import type { Driver, RecordingState, Telemetry } from "./protocol";

/** How the operator takes over a rollout and hands it back (app/teleop/session.py). */
export const TAKEOVER_HINT = "Hold LB or RB (or a drive key) to take over; let go to hand back";

export const DRIVER_LABEL: Record<Driver, string> = { policy: "Policy driving", you: "You are driving" };

/** Who the indicator shows: a driver while the take runs, or that nobody drives (paused, over). */
export type RolloutPhase = Driver | "paused" | "stopped";

export interface RolloutView {
  policyId: number;
  phase: RolloutPhase;
  /** The indicator's big words. */
  label: string;
  /** "you drove 12 of 300 steps". */
  share: string;
  /** What the operator can do now. */
  hint: string;
  steps: number;
  interventionSteps: number;
}

/** "you drove 12 of 300 steps": of the take's recorded steps, those the operator drove. */
export function shareText(interventionSteps: number, steps: number): string {
  return `you drove ${interventionSteps} of ${steps} step${steps === 1 ? "" : "s"}`;
}

const PHASE_LABEL: Record<Exclude<RolloutPhase, Driver>, string> = {
  paused: "Rollout paused",
  stopped: "Rollout over",
};

function phaseOf(state: RecordingState, driver: Driver): RolloutPhase | null {
  switch (state) {
    case "recording":
      return driver;
    case "paused":
    case "stopped":
      return state;
    default:
      return null; // idle: free driving, no rollout
  }
}

/**
 * The rollout indicator for this telemetry, or null outside a rollout. While the take
 * records, the telemetry's `driver` says who chose this step's action; a paused take
 * stands still (nobody drives) and a stopped one waits to be saved or discarded.
 */
export function rolloutView(telemetry: Telemetry | null | undefined): RolloutView | null {
  if (!telemetry || telemetry.policy_id === null) return null;
  const { recording } = telemetry;
  const phase = phaseOf(recording.state, telemetry.driver);
  if (phase === null) return null;
  const hint =
    phase === "stopped"
      ? "The rollout is over: save it or discard it below"
      : phase === "paused"
        ? "Nothing moves until the take resumes"
        : TAKEOVER_HINT;
  return {
    policyId: telemetry.policy_id,
    phase,
    label: phase === "you" || phase === "policy" ? DRIVER_LABEL[phase] : PHASE_LABEL[phase],
    share: shareText(recording.intervention_steps, recording.steps),
    hint,
    steps: recording.steps,
    interventionSteps: recording.intervention_steps,
  };
}

type PickerPolicy = Pick<Policy, "id" | "algo" | "task" | "metrics" | "artifacts">;

/** A rollout runs the policy's exported ONNX graph, checked against its contract (app/teleop/rollout.py). */
export function canRollOut(policy: Pick<Policy, "artifacts">): boolean {
  return "onnx" in policy.artifacts && "contract" in policy.artifacts;
}

const TASK_NAME: Record<string, string> = { base: "Base", full: "Full" };

/** "3 · ppo · Full · framed 95%" (the framed rate only where it was measured). */
export function policyOptionLabel(policy: PickerPolicy): string {
  const parts = [String(policy.id), policy.algo, TASK_NAME[policy.task] ?? policy.task];
  if (metric(policy.metrics, "framed_rate") !== null) parts.push(`framed ${framedText(policy.metrics)}`);
  if (!canRollOut(policy)) parts.push("no ONNX file yet");
  return parts.join(" · ");
}

/** The picker's choice after the list changed: the same policy while it can run, else the first that can. */
export function choosePolicy(policies: readonly PickerPolicy[], current: number | null): number | null {
  const runnable = policies.filter(canRollOut);
  if (current !== null && runnable.some((p) => p.id === current)) return current;
  return runnable[0]?.id ?? null;
}
