// Pure geometry for the schematic drawings (framing plot, playback frame, path).
import { FRAME, TARGET } from "../teleop/protocol";

/** The subject's box is about 0.3 as wide as tall (a standing figure). */
export const SUBJECT_ASPECT = 0.3;

export interface Box {
  left: number;
  top: number;
  width: number;
  height: number;
}

/**
 * The box of a subject centred at (x, y) whose bounding box covers `area` percent of
 * the 120 x 80 frame, with width/height = SUBJECT_ASPECT.
 */
export function subjectBox(x: number, y: number, area: number, aspect = SUBJECT_ASPECT): Box {
  const pixels = (Math.max(0, area) / 100) * FRAME.width * FRAME.height;
  const height = Math.sqrt(pixels / aspect);
  const width = height * aspect;
  return { left: x - width / 2, top: y - height / 2, width, height };
}

export const TARGET_BOX: Box = subjectBox(TARGET.x, TARGET.y, TARGET.area);

/** Map [lo, hi] onto [a, b] (b < a flips, as canvas y grows downwards). */
export function scale(value: number, lo: number, hi: number, a: number, b: number): number {
  if (hi === lo) return (a + b) / 2;
  return a + ((value - lo) / (hi - lo)) * (b - a);
}

export interface Bounds {
  minX: number;
  maxX: number;
  minY: number;
  maxY: number;
}

/** Bounds of the points (nulls skipped), padded and squared so metres look like metres. */
export function squareBounds(xs: readonly (number | null)[], ys: readonly (number | null)[], pad = 0.5): Bounds {
  let minX = Infinity;
  let maxX = -Infinity;
  let minY = Infinity;
  let maxY = -Infinity;
  xs.forEach((x, i) => {
    const y = ys[i];
    if (x == null || y == null) return;
    minX = Math.min(minX, x);
    maxX = Math.max(maxX, x);
    minY = Math.min(minY, y);
    maxY = Math.max(maxY, y);
  });
  if (!Number.isFinite(minX)) return { minX: -1, maxX: 1, minY: -1, maxY: 1 };
  const cx = (minX + maxX) / 2;
  const cy = (minY + maxY) / 2;
  const half = Math.max(maxX - minX, maxY - minY) / 2 + pad;
  return { minX: cx - half, maxX: cx + half, minY: cy - half, maxY: cy + half };
}

/** The index of the last sample at or before time t (series sorted by time), or -1. */
export function indexAt(times: readonly number[], t: number): number {
  let lo = 0;
  let hi = times.length - 1;
  let found = -1;
  while (lo <= hi) {
    const mid = (lo + hi) >> 1;
    if ((times[mid] ?? Infinity) <= t) {
      found = mid;
      lo = mid + 1;
    } else {
      hi = mid - 1;
    }
  }
  return found;
}

export interface Point {
  x: number;
  y: number;
}

/** What the top-down sketch reads of a demo's series (metres, world frame). */
export interface SketchSeries {
  robot_x: readonly (number | null)[];
  robot_y: readonly (number | null)[];
  subject_x: readonly (number | null)[];
  subject_y: readonly (number | null)[];
}

/**
 * Where the subject stood at each step (one point per robot sample): the series' own
 * position (a follow's subject walks, a shot may place it anywhere), or the origin at a
 * step that says nothing (demos recorded before the subject could move stood it there).
 */
export function subjectPath(series: SketchSeries): Point[] {
  return series.robot_x.map((_, i) => {
    const x = series.subject_x[i];
    const y = series.subject_y[i];
    return x != null && y != null ? { x, y } : { x: 0, y: 0 };
  });
}

/** True when the subject is not at one place the whole demo (the sketch then draws its walk). */
export function subjectMoves(path: readonly Point[]): boolean {
  const first = path[0];
  return first !== undefined && path.some((p) => p.x !== first.x || p.y !== first.y);
}

/** The sketch's bounds: the robot's path and the subject's, so both are in the picture. */
export function sketchBounds(series: SketchSeries, pad = 0.6): Bounds {
  const subject = subjectPath(series);
  const origin = subject.length === 0 ? [0] : [];
  return squareBounds(
    [...series.robot_x, ...subject.map((p) => p.x), ...origin],
    [...series.robot_y, ...subject.map((p) => p.y), ...origin],
    pad,
  );
}
