// Metric points (GET /api/jobs/{id}/metrics) → the series of the learning-curve plots.
// Which keys a point holds varies by algorithm and by moment (no mean_return before the
// first episode ends), so a missing or non-finite value is skipped, never drawn as 0.
import type { MetricPoint } from "../api/types";

export interface Series {
  key: string;
  label: string;
  colour: string;
  /** [timesteps, value], in timestep order. */
  points: [number, number][];
}

export interface SeriesSpec {
  key: string;
  label: string;
  colour: string;
}

export interface CurveSpec {
  testid: string;
  title: string;
  series: SeriesSpec[];
  /** A fixed value range (rates), or undefined to fit the data. */
  range?: [number, number];
}

export const CURVE_RETURN: CurveSpec = {
  testid: "job-curve-return",
  title: "Mean return",
  series: [{ key: "mean_return", label: "mean return", colour: "#4fc3f7" }],
};
export const CURVE_SUCCESS: CurveSpec = {
  testid: "job-curve-success",
  title: "Success rate",
  series: [{ key: "success_rate", label: "success rate", colour: "#66bb6a" }],
  range: [0, 1],
};
/** GAIL's discriminator: loss near ln 2 ≈ 0.69 and accuracy near 0.5 mean it cannot tell. */
export const CURVE_DISC: CurveSpec = {
  testid: "job-curve-disc",
  title: "Discriminator",
  series: [
    { key: "disc_loss", label: "loss", colour: "#ffb74d" },
    { key: "disc_acc", label: "accuracy", colour: "#ce93d8" },
  ],
};

/** BC's fit: the negative log-likelihood of the demos' actions, falling as it imitates. */
export const CURVE_BC: CurveSpec = {
  testid: "job-curve-bc",
  title: "BC fit (demo actions' negative log-likelihood)",
  series: [{ key: "bc_neglogp", label: "neg. log-likelihood", colour: "#ffb74d" }],
};

/** The curves of a job of `algo`: return and success for all, the discriminator for GAIL, the fit for BC. */
export function curvesFor(algo: string | null): CurveSpec[] {
  if (algo === "gail") return [CURVE_RETURN, CURVE_SUCCESS, CURVE_DISC];
  if (algo === "bc") return [CURVE_RETURN, CURVE_SUCCESS, CURVE_BC];
  return [CURVE_RETURN, CURVE_SUCCESS];
}

export function seriesOf(points: readonly MetricPoint[], spec: SeriesSpec): Series {
  const out: [number, number][] = [];
  for (const point of points) {
    const value = point.values[spec.key];
    if (typeof value !== "number" || !Number.isFinite(value) || !Number.isFinite(point.timesteps)) continue;
    out.push([point.timesteps, value]);
  }
  out.sort((a, b) => a[0] - b[0]);
  return { ...spec, points: out };
}

export function curveSeries(points: readonly MetricPoint[], curve: CurveSpec): Series[] {
  return curve.series.map((spec) => seriesOf(points, spec));
}

export interface Bounds {
  x: [number, number];
  y: [number, number];
}

/**
 * The axes' extent over every series: x from 0 (training starts there), y fitted with a
 * little room, or `range` widened to hold values outside it. Null with no points at all.
 */
export function plotBounds(series: readonly Series[], range?: [number, number]): Bounds | null {
  const all = series.flatMap((s) => s.points);
  if (all.length === 0) return null;
  const xs = all.map((p) => p[0]);
  const ys = all.map((p) => p[1]);
  const xMax = Math.max(...xs);
  let lo = Math.min(...ys);
  let hi = Math.max(...ys);
  if (range) {
    lo = Math.min(lo, range[0]);
    hi = Math.max(hi, range[1]);
  } else {
    const pad = hi > lo ? (hi - lo) * 0.08 : Math.max(1, Math.abs(hi) * 0.1);
    lo -= pad;
    hi += pad;
  }
  return { x: [0, xMax > 0 ? xMax : 1], y: [lo, hi] };
}

/** The latest value of each series, for the legend ("mean return −35.8"). */
export function lastValue(series: Series): number | null {
  const last = series.points[series.points.length - 1];
  return last ? last[1] : null;
}

/** Axis labels: 950, 16k, 2.5k, 1.2M. */
export function axisSteps(steps: number): string {
  if (steps < 1000) return String(Math.round(steps));
  if (steps < 1_000_000) return `${steps < 10_000 ? (steps / 1000).toFixed(1).replace(/\.0$/, "") : Math.round(steps / 1000)}k`;
  return `${(steps / 1_000_000).toFixed(1).replace(/\.0$/, "")}M`;
}

/** A y-axis label with as many digits as the axis' span needs. */
export function axisValue(value: number, span: number): string {
  const digits = span >= 100 ? 0 : span >= 10 ? 1 : span >= 1 ? 2 : 3;
  return value.toFixed(digits);
}
