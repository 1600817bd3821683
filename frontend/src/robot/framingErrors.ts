// The live framing-error plots' data: for each step of a run, how far the subject is from
// where the shot wants it, on the robot and on its sim twin. Errors are signed (value -
// target), in the frame's units (120 x 80) for x and y and percent points for the area.
import { heightPct, pctText, widthPct } from "../components/format";
import { TARGET } from "../teleop/protocol";
import type { LiveSample, LiveStep } from "./liveMessages";

export const ERROR_KEYS = ["x", "y", "area"] as const;
export type ErrorKey = (typeof ERROR_KEYS)[number];

export interface ErrorPoint {
  step: number;
  /** False where the subject was out of frame: its x, y and area mean nothing (a gap). */
  visible: boolean;
  x: number;
  y: number;
  area: number;
}

/** A run is at most 600 s at 30 Hz (18,000 steps); past this the oldest points go. */
export const MAX_POINTS = 20_000;

/** The signed framing error of one sample: x - 60, y - 40, area - 10. */
export function framingError(sample: Pick<LiveSample, "x" | "y" | "area">): Record<ErrorKey, number> {
  return { x: sample.x - TARGET.x, y: sample.y - TARGET.y, area: sample.area - TARGET.area };
}

export function errorPoint(step: number, sample: LiveSample): ErrorPoint {
  return { step, visible: sample.visible, ...framingError(sample) };
}

/**
 * The real and sim error series of the run shown. A step of another run starts them over;
 * the sim series stops at the twin's last step (the feed then holds that step, which would
 * draw as a flat line for the rest of the run).
 */
export class ErrorSeries {
  runId: number | null = null;
  real: ErrorPoint[] = [];
  sim: ErrorPoint[] = [];
  /** Bumped on every change, so a canvas redraws only when there is something new. */
  version = 0;
  private simDone = false;

  push(message: LiveStep): void {
    if (message.run_id !== this.runId) this.reset(message.run_id);
    append(this.real, errorPoint(message.step, message.real));
    if (message.sim && !this.simDone) {
      append(this.sim, errorPoint(message.step, message.sim));
      // The step the twin ended in is its last real one: keep it, then no more.
      if (message.sim_ended) this.simDone = true;
    }
    this.version += 1;
  }

  reset(runId: number | null = null): void {
    this.runId = runId;
    this.real = [];
    this.sim = [];
    this.simDone = false;
    this.version += 1;
  }
}

function append(points: ErrorPoint[], point: ErrorPoint): void {
  const last = points[points.length - 1];
  if (last && point.step <= last.step) return; // a repeated or late step: one point per step
  points.push(point);
  if (points.length > MAX_POINTS) points.splice(0, points.length - MAX_POINTS);
}

/** The smallest half-range of each strip, so that noise around the target is not blown up
 * into a dramatic wiggle: 5 frame units, 2 percent points. */
export const MIN_HALF_RANGE: Record<ErrorKey, number> = { x: 5, y: 5, area: 2 };

/** A strip's value range: symmetric about 0 (the target), fitted to the seen errors with a
 * little room, never below MIN_HALF_RANGE. Unseen points do not count. */
export function errorRange(series: readonly (readonly ErrorPoint[])[], key: ErrorKey): [number, number] {
  let most = 0;
  for (const points of series) for (const p of points) if (p.visible) most = Math.max(most, Math.abs(p[key]));
  const half = Math.max(MIN_HALF_RANGE[key], most * 1.1);
  return [-half, half];
}

/** The step axis: from the first step seen to the last (at least one step wide). */
export function stepRange(series: readonly (readonly ErrorPoint[])[]): [number, number] {
  let lo = Infinity;
  let hi = -Infinity;
  for (const points of series) {
    const first = points[0];
    const last = points[points.length - 1];
    if (first) lo = Math.min(lo, first.step);
    if (last) hi = Math.max(hi, last.step);
  }
  if (!Number.isFinite(lo)) return [0, 1];
  return [lo, Math.max(hi, lo + 1)];
}

/**
 * An error as the page shows it, a percentage of the frame: x of its width, y of its
 * height, area already in percent points; signed so that positive means right, above (y
 * runs down the frame) and too big, the way a plot with "up" for those reads.
 */
export function errorPct(key: ErrorKey, error: number): number {
  if (key === "x") return widthPct(error);
  if (key === "y") return -heightPct(error);
  return error;
}

/** The words for a positive and a negative `errorPct` of each key. */
export const ERROR_WORDS: Record<ErrorKey, { up: string; down: string }> = {
  x: { up: "right", down: "left" },
  y: { up: "above", down: "below" },
  area: { up: "too big", down: "too small" },
};

/** "right 3.3%", "below 5.0%", "too small 2.0%", "on target": an error in words. */
export function errorWords(key: ErrorKey, error: number): string {
  const value = errorPct(key, error);
  const text = pctText(Math.abs(value), 1);
  return text === pctText(0, 1) ? "on target" : `${value > 0 ? ERROR_WORDS[key].up : ERROR_WORDS[key].down} ${text}`;
}

/** The latest visible error of a series, for the legend; null when none. */
export function latestError(points: readonly ErrorPoint[], key: ErrorKey): number | null {
  for (let i = points.length - 1; i >= 0; i--) {
    const p = points[i];
    if (p?.visible) return p[key];
  }
  return null;
}
