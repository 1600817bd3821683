import { useEffect, useRef } from "preact/hooks";
import {
  ERROR_KEYS,
  ERROR_WORDS,
  type ErrorKey,
  type ErrorPoint,
  type ErrorSeries,
  errorPct,
  errorRange,
  errorWords,
  latestError,
  stepRange,
} from "../robot/framingErrors";
import { pctText } from "./format";
import { scale } from "./geometry";

const WIDTH = 640;
const HEIGHT = 282;
const LEFT = 100; // room for the axis labels ("too small 2.0%")
const RIGHT = WIDTH - 8;
const BOTTOM_AXIS = 16;
const TITLE_HEIGHT = 14;

export const REAL_COLOUR = "#4fc3f7";
export const SIM_COLOUR = "#ffb74d";

/** Each strip's title (the error's direction words are `ERROR_WORDS`). */
const TITLES: Record<ErrorKey, string> = { x: "across the frame", y: "up and down the frame", area: "size" };

function line(ctx: CanvasRenderingContext2D, points: readonly ErrorPoint[], key: ErrorKey, steps: [number, number], range: [number, number], top: number, bottom: number) {
  const [lo, hi] = range;
  ctx.beginPath();
  let pen = false;
  for (const p of points) {
    if (!p.visible) {
      pen = false; // a gap where the subject is out of frame
      continue;
    }
    const px = scale(p.step, steps[0], steps[1], LEFT, RIGHT);
    const py = scale(Math.min(hi, Math.max(lo, errorPct(key, p[key]))), lo, hi, bottom, top);
    if (pen) ctx.lineTo(px, py);
    else ctx.moveTo(px, py);
    pen = true;
  }
  ctx.stroke();
}

/** Three strips (across, up and down, size) against the step, real and sim in two colours, on target dashed. */
export function drawFramingErrors(ctx: CanvasRenderingContext2D, series: ErrorSeries): void {
  ctx.clearRect(0, 0, WIDTH, HEIGHT);
  const both = [series.real, series.sim];
  const steps = stepRange(both);
  const stripHeight = (HEIGHT - BOTTOM_AXIS) / ERROR_KEYS.length;
  ctx.font = "11px system-ui, sans-serif";
  ERROR_KEYS.forEach((key, i) => {
    const top = i * stripHeight + TITLE_HEIGHT + 4;
    const bottom = (i + 1) * stripHeight - 6;
    const words = ERROR_WORDS[key];
    // The range is symmetric about the target in frame units; in percent it stays so.
    const half = Math.abs(errorPct(key, errorRange(both, key)[1]));
    const range: [number, number] = [-half, half];
    ctx.setLineDash([]);
    ctx.lineWidth = 1;
    ctx.strokeStyle = "#333a44";
    ctx.strokeRect(LEFT, top, RIGHT - LEFT, bottom - top);
    ctx.fillStyle = "#9aa4b2";
    ctx.fillText(TITLES[key], LEFT, top - 4);
    // The axis's ends and middle beside the box, at the heights they name, each with a
    // tick: a scale, not a reading.
    const extent = pctText(half, half >= 10 ? 0 : 1);
    const ticks: [number, string][] = [
      [half, `${words.up} ${extent}`],
      [0, "on target"],
      [-half, `${words.down} ${extent}`],
    ];
    ctx.textAlign = "right";
    for (const [value, label] of ticks) {
      const y = scale(value, -half, half, bottom, top);
      ctx.fillText(label, LEFT - 6, y + 4);
      ctx.beginPath();
      ctx.moveTo(LEFT - 4, y);
      ctx.lineTo(LEFT, y);
      ctx.stroke();
    }
    ctx.textAlign = "left";
    const zero = scale(0, range[0], range[1], bottom, top);
    ctx.strokeStyle = "#e0e0e0";
    ctx.setLineDash([4, 4]);
    ctx.beginPath();
    ctx.moveTo(LEFT, zero);
    ctx.lineTo(RIGHT, zero);
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.lineWidth = 1.5;
    ctx.strokeStyle = SIM_COLOUR;
    line(ctx, series.sim, key, steps, range, top, bottom);
    ctx.strokeStyle = REAL_COLOUR;
    line(ctx, series.real, key, steps, range, top, bottom);
    // The latest errors, above the strip's right end: real, then sim.
    ctx.textAlign = "right";
    const real = latestError(series.real, key);
    const sim = latestError(series.sim, key);
    const simText = `sim now: ${sim === null ? "—" : errorWords(key, sim)}`;
    ctx.fillStyle = SIM_COLOUR;
    ctx.fillText(simText, RIGHT, top - 4);
    ctx.fillStyle = REAL_COLOUR;
    ctx.fillText(`real now: ${real === null ? "—" : errorWords(key, real)}`, RIGHT - ctx.measureText(simText).width - 14, top - 4);
    ctx.textAlign = "left";
  });
  ctx.fillStyle = "#9aa4b2";
  ctx.fillText(`step ${Math.round(steps[0])}`, LEFT, HEIGHT - 3);
  ctx.textAlign = "right";
  ctx.fillText(`step ${Math.round(steps[1])}`, RIGHT, HEIGHT - 3);
  ctx.textAlign = "left";
  ctx.lineWidth = 1;
}

/** The live framing errors of the run shown, redrawn on animation frames when a step came in. */
export function FramingErrorPlot({ series }: { series: ErrorSeries }) {
  const canvas = useRef<HTMLCanvasElement>(null);
  useEffect(() => {
    const ctx = canvas.current?.getContext("2d");
    if (!ctx) return;
    let drawn = -1;
    let frame = 0;
    const loop = () => {
      if (series.version !== drawn) {
        drawn = series.version;
        drawFramingErrors(ctx, series);
      }
      frame = requestAnimationFrame(loop);
    };
    frame = requestAnimationFrame(loop);
    return () => cancelAnimationFrame(frame);
  }, [series]);
  return (
    <section class="panel plot">
      <h3>
        Framing error vs step: <span class="legend-real">real</span> and <span class="legend-sim">sim</span>
      </h3>
      <canvas
        ref={canvas}
        width={WIDTH}
        height={HEIGHT}
        data-testid="framing-error-plot"
        aria-label="How far the subject is from where the shot wants it, against the step, on the robot (real) and its sim twin: across the frame and up and down it (percent of the frame), and its size (percent points of the frame); on target dashed"
      />
    </section>
  );
}
