// Number and date formatting: what a filmmaker reads in the tables, captions and plots.
//
// Framing arrives in the paper's frame units (docs/task.md, "Units and frames"): the frame
// is 120 wide and 80 high, x to the right and y down from the top, the target is the centre
// (60, 40); area is already a percent of the frame. The UI shows positions as percentages
// of the frame instead: x and y as the offset from the centre in percent of the frame's
// width and height, so "+10%" means one tenth of the frame right of (or below) centre.
import { FRAME, TARGET } from "../teleop/protocol";

export function num(value: number | null | undefined, digits = 2): string {
  return value == null || !Number.isFinite(value) ? "—" : value.toFixed(digits);
}

/** "2026-12-12 17:01" in the viewer's local time (the API answers UTC). */
export function shortDate(iso: string): string {
  const date = new Date(iso);
  if (Number.isNaN(date.getTime())) return iso;
  const pad = (n: number) => String(n).padStart(2, "0");
  return `${date.getFullYear()}-${pad(date.getMonth() + 1)}-${pad(date.getDate())} ${pad(date.getHours())}:${pad(date.getMinutes())}`;
}

// -- framing as percentages of the frame -------------------------------------------------

/** A horizontal distance in frame units as a percent of the frame's width (120 units). */
export const widthPct = (units: number): number => (100 * units) / FRAME.width;
/** A vertical distance in frame units as a percent of the frame's height (80 units). */
export const heightPct = (units: number): number => (100 * units) / FRAME.height;

/** The subject's centre left (-) or right (+) of the frame's centre, in percent of the width. */
export const xOffsetPct = (x: number): number => widthPct(x - TARGET.x);
/** The subject's centre above (-) or below (+) the frame's centre, in percent of the height. */
export const yOffsetPct = (y: number): number => heightPct(y - TARGET.y);

function finite(value: number | null | undefined): value is number {
  return value != null && Number.isFinite(value);
}

/** "12%" (a share or an unsigned distance); "—" without a value. */
export function pctText(value: number | null | undefined, digits = 0): string {
  return finite(value) ? `${(Math.abs(value) < 0.5 * 10 ** -digits ? 0 : value).toFixed(digits)}%` : "—";
}

/** "3% right", "12% left", "centred": where the subject's centre is across the frame. */
export function xOffsetText(x: number): string {
  return offsetWords(xOffsetPct(x), "right", "left");
}

/** "12% below", "4% above", "centred": where the subject's centre is up and down the frame (y runs down). */
export function yOffsetText(y: number): string {
  return offsetWords(yOffsetPct(y), "below", "above");
}

function offsetWords(offset: number, positive: string, negative: string): string {
  const text = pctText(Math.abs(offset));
  return text === pctText(0) ? "centred" : `${text} ${offset > 0 ? positive : negative}`;
}

/** "3% right, 12% below, 2.0% of the frame": a framing in the frame's shares; "out of frame" unseen. */
export function framingText(x: number | null | undefined, y: number | null | undefined, area: number | null | undefined): string {
  if (!finite(x) || !finite(y) || !finite(area)) return "out of frame";
  return `${xOffsetText(x)}, ${yOffsetText(y)}, ${pctText(area, 1)} of the frame`;
}

/** A final x error (|x - 60| in frame units) as "4%" of the frame's width. */
export const xErrorText = (units: number | null | undefined, digits = 1): string =>
  finite(units) ? pctText(widthPct(units), digits) : "—";
/** A final y error (|y - 40| in frame units) as "4%" of the frame's height. */
export const yErrorText = (units: number | null | undefined, digits = 1): string =>
  finite(units) ? pctText(heightPct(units), digits) : "—";
/** An area error is already in percent points of the frame: "0.8%". */
export const areaErrorText = (points: number | null | undefined, digits = 1): string => pctText(points, digits);

// -- jerk and returns -----------------------------------------------------------

/**
 * Jerk on a readable scale: thousands ("19.9k") and millions ("1.2M") instead of
 * "1.99e+4"; two or three significant digits, as the differences that matter are
 * factors, not units.
 */
export function jerkText(value: number | null | undefined): string {
  if (!finite(value)) return "—";
  const size = Math.abs(value);
  const scaled = (divisor: number, suffix: string) => {
    const v = value / divisor;
    return `${Math.abs(v) >= 100 ? v.toFixed(0) : Math.abs(v) >= 10 ? v.toFixed(1) : v.toFixed(2)}${suffix}`;
  };
  if (size >= 1e6) return scaled(1e6, "M");
  if (size >= 1e3) return scaled(1e3, "k");
  return size >= 100 ? value.toFixed(0) : size >= 10 ? value.toFixed(1) : value.toFixed(2);
}

/** "14.2" or, beside the scripted expert's figure for scale, "14.2 (expert 14.6)". */
export function returnText(value: number | null | undefined, expert: number | null | undefined, digits = 1): string {
  if (!finite(value)) return "—";
  return finite(expert) ? `${value.toFixed(digits)} (expert ${expert.toFixed(digits)})` : value.toFixed(digits);
}
