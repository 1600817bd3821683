// The side-by-side comparison of policies: one row per metric, one column per policy,
// the best value of each row marked.
import { compact, num } from "../components/format";
import type { Policy } from "../api/types";
import { START_GROUPS, type StartGroup, metric, onnxParity, pct, summary, warmStart } from "./policyMetrics";

/** Which way is better; null: a row with no "best" (spread, episode length). */
export type Better = "higher" | "lower" | null;

export interface ComparisonRowSpec {
  id: string;
  label: string;
  better: Better;
  read: (policy: Policy) => number | null;
  format: (value: number) => string;
  /** What a missing value reads as (default "—"): a framed rate an older evaluation never measured is "not measured", not 0. */
  missing?: (policy: Policy) => string;
  /** Rows of one start group are set apart under the group's heading. */
  group?: StartGroup;
}

export interface ComparisonRow extends ComparisonRowSpec {
  values: (number | null)[];
  /** Each column's text: the value formatted, or what its absence reads as. */
  cells: string[];
  /** Column indices of the best value (ties: all of them); empty when nothing to compare. */
  best: ReadonlySet<number>;
}

const fixed = (value: number) => num(value, 2);
const DASH = "—";

/** A framed rate that is missing from an evaluation that exists was never measured (an older worker). */
const notMeasured =
  (group?: StartGroup) =>
  (policy: Policy): string =>
    summary(policy.metrics, group) !== null ? "not measured" : DASH;

/**
 * The columns holding the best value: the highest or lowest, ties included. Missing
 * values are skipped; with fewer than two values, or all of them equal, nothing is
 * "best" (a row of 0% success marked in every column would say nothing).
 */
export function bestIndices(values: readonly (number | null)[], better: Better): Set<number> {
  if (better === null) return new Set();
  const present = values.flatMap((v, i) => (v !== null && Number.isFinite(v) ? [[i, v] as const] : []));
  if (present.length < 2) return new Set();
  const pick = better === "higher" ? Math.max : Math.min;
  const target = pick(...present.map(([, v]) => v));
  const worst = (better === "higher" ? Math.min : Math.max)(...present.map(([, v]) => v));
  // A relative tolerance, so 0.1 + 0.2 and 0.3 tie.
  const tie = (v: number) => Math.abs(v - target) <= 1e-9 * Math.max(1, Math.abs(target));
  if (tie(worst)) return new Set();
  return new Set(present.filter(([, v]) => tie(v)).map(([i]) => i));
}

const OVERALL_ROWS: ComparisonRowSpec[] = [
  {
    id: "framed_rate",
    label: "framed",
    better: "higher",
    read: (p) => metric(p.metrics, "framed_rate"),
    format: pct,
    missing: notMeasured(),
  },
  { id: "success_rate", label: "completed", better: "higher", read: (p) => metric(p.metrics, "success_rate"), format: pct },
  { id: "mean_return", label: "mean return", better: "higher", read: (p) => metric(p.metrics, "mean_return"), format: fixed },
  { id: "std_return", label: "return std", better: null, read: (p) => metric(p.metrics, "std_return"), format: fixed },
  {
    id: "mean_final_area_error",
    label: "final area error",
    better: "lower",
    read: (p) => metric(p.metrics, "mean_final_area_error"),
    format: fixed,
  },
  { id: "mean_final_x_error", label: "final x error", better: "lower", read: (p) => metric(p.metrics, "mean_final_x_error"), format: fixed },
  { id: "mean_final_y_error", label: "final y error", better: "lower", read: (p) => metric(p.metrics, "mean_final_y_error"), format: fixed },
  {
    id: "mean_final_second_framing_error",
    label: "last second's framing error",
    better: "lower",
    read: (p) => metric(p.metrics, "mean_final_second_framing_error"),
    format: fixed,
  },
  { id: "mean_jerk", label: "jerk", better: "lower", read: (p) => metric(p.metrics, "mean_jerk"), format: compact },
  { id: "mean_length", label: "episode length", better: null, read: (p) => metric(p.metrics, "mean_length"), format: (v) => num(v, 0) },
  { id: "onnx_parity", label: "ONNX parity", better: "lower", read: (p) => onnxParity(p.metrics), format: (v) => v.toExponential(1) },
  // The ablation: what BC's warm start framed alone, before any GAIL step (no "best": it is not the policy's own figure).
  { id: "warm_start.framed_rate", label: "warm start alone: framed", better: null, read: (p) => warmStart(p.metrics)?.framedRate ?? null, format: pct },
];

const GROUP_ROWS: ComparisonRowSpec[] = START_GROUPS.flatMap((group): ComparisonRowSpec[] => [
  {
    id: `${group}.framed_rate`,
    label: `${group}: framed`,
    better: "higher",
    read: (p) => metric(p.metrics, "framed_rate", group),
    format: pct,
    missing: notMeasured(group),
    group,
  },
  {
    id: `${group}.success_rate`,
    label: `${group}: completed`,
    better: "higher",
    read: (p) => metric(p.metrics, "success_rate", group),
    format: pct,
    group,
  },
  {
    id: `${group}.mean_return`,
    label: `${group}: return`,
    better: "higher",
    read: (p) => metric(p.metrics, "mean_return", group),
    format: fixed,
    group,
  },
]);

export const COMPARISON_ROWS: readonly ComparisonRowSpec[] = [...OVERALL_ROWS, ...GROUP_ROWS];

export function comparisonRows(policies: readonly Policy[], specs: readonly ComparisonRowSpec[] = COMPARISON_ROWS): ComparisonRow[] {
  return specs.map((spec) => {
    const values = policies.map((p) => spec.read(p));
    const cells = values.map((value, i) => (value !== null ? spec.format(value) : (spec.missing?.(policies[i]!) ?? DASH)));
    return { ...spec, values, cells, best: bestIndices(values, spec.better) };
  });
}
