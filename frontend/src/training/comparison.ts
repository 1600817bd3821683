// The side-by-side comparison of policies: one row per metric, one column per policy,
// the best value of each row marked.
import { areaErrorText, jerkText, num, pctText, widthPct, xErrorText, yErrorText } from "../components/format";
import { FRAMING_HELP, JERK_HELP, RETURN_HELP, exportHelp } from "../components/metricHelp";
import type { Policy } from "../api/types";
import type { ExpertFigure } from "./expert";
import { START_GROUPS, type StartGroup, exportMatches, metric, pct, summary, warmStart } from "./policyMetrics";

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
  /** What the row's figure means, in plain words (the row heading's tooltip). */
  help?: string;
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
  {
    id: "mean_return",
    label: "mean return",
    better: "higher",
    read: (p) => metric(p.metrics, "mean_return"),
    format: fixed,
    help: RETURN_HELP,
  },
  { id: "std_return", label: "return std", better: null, read: (p) => metric(p.metrics, "std_return"), format: fixed },
  {
    id: "mean_final_area_error",
    label: "final area error",
    better: "lower",
    read: (p) => metric(p.metrics, "mean_final_area_error"),
    format: (v) => areaErrorText(v),
    help: FRAMING_HELP.area,
  },
  {
    id: "mean_final_x_error",
    label: "final x off-centre",
    better: "lower",
    read: (p) => metric(p.metrics, "mean_final_x_error"),
    format: (v) => xErrorText(v),
    help: FRAMING_HELP.x,
  },
  {
    id: "mean_final_y_error",
    label: "final y off-centre",
    better: "lower",
    read: (p) => metric(p.metrics, "mean_final_y_error"),
    format: (v) => yErrorText(v),
    help: FRAMING_HELP.y,
  },
  {
    id: "mean_final_second_framing_error",
    label: "off-centre over the last second",
    better: "lower",
    read: (p) => metric(p.metrics, "mean_final_second_framing_error"),
    // A distance in frame units, x and y together: read against the width (120 units).
    format: (v) => pctText(widthPct(v), 1),
    help:
      "How far the subject's centre was from the frame's centre over the shot's last second, on average, in percent " +
      "of the frame's width (a second with the subject out of frame counts as the farthest a seen subject can be).",
  },
  { id: "mean_jerk", label: "jerk", better: "lower", read: (p) => metric(p.metrics, "mean_jerk"), format: jerkText, help: JERK_HELP },
  { id: "mean_length", label: "episode length", better: null, read: (p) => metric(p.metrics, "mean_length"), format: (v) => num(v, 0) },
  {
    id: "onnx_parity",
    label: "export check",
    // Passed or not: a smaller difference below the tolerance is no better a policy.
    better: null,
    read: (p) => {
      const matches = exportMatches(p.metrics);
      return matches === null ? null : Number(matches);
    },
    format: (v) => (v ? "matches" : "differs"),
    help: exportHelp(null),
  },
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

/**
 * The scripted expert's return on each policy's task, right under the mean return: the
 * scale a return is read against. A row only when some column has an expert figure.
 */
function expertRow(experts: ReadonlyMap<string, ExpertFigure>): ComparisonRowSpec {
  return {
    id: "expert.mean_return",
    label: "expert's return (same task)",
    better: null, // the yardstick, not a contender
    read: (p) => experts.get(p.task)?.meanReturn ?? null,
    format: fixed,
    help: "The scripted expert's mean return on the policy's task, evaluated as the policies are: the scale for the return above.",
  };
}

export function comparisonRows(
  policies: readonly Policy[],
  specs: readonly ComparisonRowSpec[] = COMPARISON_ROWS,
  experts: ReadonlyMap<string, ExpertFigure> = new Map(),
): ComparisonRow[] {
  const withExpert = policies.some((p) => experts.has(p.task))
    ? specs.flatMap((spec) => (spec.id === "mean_return" ? [spec, expertRow(experts)] : [spec]))
    : specs;
  return withExpert.map((spec) => {
    const values = policies.map((p) => spec.read(p));
    const cells = values.map((value, i) => (value !== null ? spec.format(value) : (spec.missing?.(policies[i]!) ?? DASH)));
    return { ...spec, values, cells, best: bestIndices(values, spec.better) };
  });
}

/** "Comparison of 3 policies"; one policy alone is not a comparison: its figures, and how to compare. */
export function comparisonTitle(policies: readonly Pick<Policy, "id">[]): string {
  const only = policies.length === 1 ? policies[0] : undefined;
  return only ? `Policy ${only.id} (tick more policies to compare)` : `Comparison of ${policies.length} policies`;
}
