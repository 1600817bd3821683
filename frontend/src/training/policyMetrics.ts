// Reading a policy's evaluation (PolicyPublic.metrics, free-form JSON in the spec):
// `overall` and `by_start[group]` hold worker.evaluation's summaries, `warm_start` the
// BC warm start's own (GAIL), `selection` which checkpoint the run kept. Anything missing or of the wrong type reads as null (a
// policy evaluated by an older worker, say: it has no `framed_rate`). Whether a policy is
// ready to deploy is the server's word (PolicyPublic.ready and .readiness, app.library.policies).
import type { Policy } from "../api/types";

export const START_GROUPS = ["left", "centre", "right", "random"] as const;
export type StartGroup = (typeof START_GROUPS)[number];

/** The numeric fields of a summary the UI shows. */
export type SummaryKey =
  /** Completed with the subject centred at the end: the headline figure. */
  | "framed_rate"
  /** Completed the shot, framed or not ("completed" in the UI). */
  | "success_rate"
  | "mean_final_second_framing_error"
  | "mean_return"
  | "std_return"
  | "mean_final_area_error"
  | "mean_final_x_error"
  | "mean_final_y_error"
  | "mean_length"
  | "mean_jerk"
  | "episodes";

function record(value: unknown): Record<string, unknown> | null {
  return value !== null && typeof value === "object" && !Array.isArray(value) ? (value as Record<string, unknown>) : null;
}

function finite(value: unknown): number | null {
  return typeof value === "number" && Number.isFinite(value) ? value : null;
}

/** The summary over all episodes (no group) or over one start group. */
export function summary(metrics: Policy["metrics"], group?: StartGroup): Record<string, unknown> | null {
  if (group === undefined) return record(metrics["overall"]);
  return record(record(metrics["by_start"])?.[group]);
}

export function metric(metrics: Policy["metrics"], key: SummaryKey, group?: StartGroup): number | null {
  return finite(summary(metrics, group)?.[key]);
}

/** Max |ONNX − SB3| over the export's check observations. */
export function onnxParity(metrics: Policy["metrics"]): number | null {
  return finite(metrics["onnx_parity_max_abs_error"]);
}

/**
 * The largest action difference between the exported ONNX file and the trained policy that
 * still counts as the same policy (worker/export.py, PARITY_TOLERANCE): actions run from -1
 * to 1, so 1e-5 is far below anything a robot could act on.
 */
export const PARITY_TOLERANCE = 1e-5;

/**
 * Whether the ONNX file (what a robot runs) acts as the trained policy, as the worker's
 * `parity_holds` decides: within the tolerance of SB3's actions, or, where float32 rounding
 * alone parts those, within it of the exact network and no further from it than SB3 is.
 * Null without an export check.
 */
export function exportMatches(metrics: Policy["metrics"]): boolean | null {
  const error = onnxParity(metrics);
  if (error === null) return null;
  if (error <= PARITY_TOLERANCE) return true;
  const report = record(metrics["onnx_parity"]);
  const exact = finite(report?.["onnx_vs_exact"]);
  const sb3 = finite(report?.["sb3_vs_exact"]);
  return exact !== null && sb3 !== null && exact <= PARITY_TOLERANCE && exact <= sb3;
}

/** The export check in words: "matches" (a robot runs what was trained), "differs", or "—". */
export function exportCheckText(metrics: Policy["metrics"]): string {
  const matches = exportMatches(metrics);
  return matches === null ? "—" : matches ? "matches" : "differs";
}

/** "timeout 12, success 4": the episodes' outcomes, most frequent first. */
export function outcomesText(metrics: Policy["metrics"], group?: StartGroup): string {
  const outcomes = record(summary(metrics, group)?.["outcomes"]);
  if (!outcomes) return "";
  return Object.entries(outcomes)
    .filter((entry): entry is [string, number] => typeof entry[1] === "number")
    .sort((a, b) => b[1] - a[1])
    .map(([name, n]) => `${name} ${n}`)
    .join(", ");
}

/** Evaluated at all: a policy whose worker died mid-evaluation has `{}`. */
export function isEvaluated(metrics: Policy["metrics"]): boolean {
  return summary(metrics) !== null;
}

/** Percent, rounded: "40%". */
export const pct = (value: number) => `${Math.round(value * 100)}%`;

/**
 * The framed rate as the table shows it: "40%"; "not measured" for a policy evaluated
 * before framed shots were scored (never 0%: it was not measured, not zero); "—" for a
 * policy not evaluated at all.
 */
export function framedText(metrics: Policy["metrics"], group?: StartGroup): string {
  const rate = metric(metrics, "framed_rate", group);
  if (rate !== null) return pct(rate);
  return summary(metrics, group) !== null ? "not measured" : "—";
}

/** The BC warm start's own evaluation (GAIL with `bc_warm_start_epochs`), if it was measured. */
export interface WarmStart {
  epochs: number | null;
  framedRate: number | null;
  successRate: number | null;
  meanReturn: number | null;
}

export function warmStart(metrics: Policy["metrics"]): WarmStart | null {
  const warm = record(metrics["warm_start"]);
  if (!warm) return null;
  return {
    epochs: finite(warm["epochs"]),
    framedRate: finite(warm["framed_rate"]),
    successRate: finite(warm["success_rate"]),
    meanReturn: finite(warm["mean_return"]),
  };
}

/** "warm start alone (10 epochs of BC): framed 30%, completed 80%". */
export function warmStartText(warm: WarmStart): string {
  const epochs = warm.epochs === null ? "" : ` (${warm.epochs} epoch${warm.epochs === 1 ? "" : "s"} of BC)`;
  const framed = warm.framedRate === null ? "not measured" : pct(warm.framedRate);
  const completed = warm.successRate === null ? "" : `, completed ${pct(warm.successRate)}`;
  return `warm start alone${epochs}: framed ${framed}${completed}`;
}

/** Which of the policies the run passed through it kept (worker.algorithms.selection). */
export interface Selection {
  chosenSteps: number;
  /** The policy the run ended with, on the evaluation's episodes, when it was not the one kept. */
  lastPolicy: { steps: number | null; framedRate: number | null; meanReturn: number | null } | null;
}

export function selection(metrics: Policy["metrics"]): Selection | null {
  const chosen = record(metrics["selection"]);
  const steps = finite(chosen?.["chosen_steps"]);
  if (!chosen || steps === null) return null;
  const last = record(chosen["last_policy"]);
  return {
    chosenSteps: steps,
    lastPolicy: last && {
      steps: finite(last["steps"]),
      framedRate: finite(last["framed_rate"]),
      meanReturn: finite(last["mean_return"]),
    },
  };
}

/** "kept the policy of 600k steps; the last (1M) framed 0%"; null when the last was kept. */
export function selectionText(chosen: Selection, stepsLabel: (steps: number) => string): string | null {
  const last = chosen.lastPolicy;
  if (!last) return null;
  const when = last.steps === null ? "" : ` (${stepsLabel(last.steps)})`;
  const framed = last.framedRate === null ? "not measured" : pct(last.framedRate);
  if (chosen.chosenSteps === 0) {
    // An improve job's GAIL fine-tune whose candidates all framed less than its start.
    return `kept the policy it started from; the last${when} framed ${framed}`;
  }
  return `kept the policy of ${stepsLabel(chosen.chosenSteps)} steps; the last${when} framed ${framed}`;
}

/** "not ready: frames 40% of evaluation shots, below 90%"; null for a ready policy. */
export function notReadyText(policy: Pick<Policy, "ready" | "readiness">): string | null {
  if (policy.ready) return null;
  return policy.readiness ? `not ready: ${policy.readiness}` : "not ready";
}
