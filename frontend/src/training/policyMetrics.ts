// Reading a policy's evaluation (PolicyPublic.metrics, free-form JSON in the spec):
// `overall` and `by_start[group]` hold worker.evaluation's summaries. Anything missing
// or of the wrong type reads as null (a policy evaluated by an older worker, say).
import type { Policy } from "../api/types";

export const START_GROUPS = ["left", "centre", "right", "random"] as const;
export type StartGroup = (typeof START_GROUPS)[number];

/** The numeric fields of a summary the UI shows. */
export type SummaryKey =
  | "success_rate"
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
