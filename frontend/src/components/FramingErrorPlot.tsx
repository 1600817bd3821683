import { useEffect, useRef } from "preact/hooks";
import { ERROR_KEYS, type ErrorKey, type ErrorPoint, type ErrorSeries, errorRange, latestError, stepRange } from "../robot/framingErrors";
import { scale } from "./geometry";

const WIDTH = 640;
const HEIGHT = 270;
const LEFT = 52;
const RIGHT = WIDTH - 8;
const BOTTOM_AXIS = 16;

export const REAL_COLOUR = "#4fc3f7";
export const SIM_COLOUR = "#ffb74d";

const LABELS: Record<ErrorKey, string> = { x: "x error", y: "y error", area: "area error %" };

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
    const py = scale(Math.min(hi, Math.max(lo, p[key])), lo, hi, bottom, top);
    if (pen) ctx.lineTo(px, py);
    else ctx.moveTo(px, py);
    pen = true;
  }
  ctx.stroke();
}

/** Three strips (x, y, area error) against the step, real and sim in two colours, 0 (on target) dashed. */
export function drawFramingErrors(ctx: CanvasRenderingContext2D, series: ErrorSeries): void {
  ctx.clearRect(0, 0, WIDTH, HEIGHT);
  const both = [series.real, series.sim];
  const steps = stepRange(both);
  const stripHeight = (HEIGHT - BOTTOM_AXIS) / ERROR_KEYS.length;
  ctx.font = "11px system-ui, sans-serif";
  ERROR_KEYS.forEach((key, i) => {
    const top = i * stripHeight + 6;
    const bottom = (i + 1) * stripHeight - 6;
    const range = errorRange(both, key);
    ctx.setLineDash([]);
    ctx.lineWidth = 1;
    ctx.strokeStyle = "#333a44";
    ctx.strokeRect(LEFT, top, RIGHT - LEFT, bottom - top);
    ctx.fillStyle = "#9aa4b2";
    ctx.fillText(LABELS[key], 4, top + 11);
    ctx.fillText(`±${range[1] >= 10 ? Math.round(range[1]) : range[1].toFixed(1)}`, 4, top + 24);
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
    // The latest errors, right-aligned in the strip: real, then sim.
    ctx.textAlign = "right";
    const real = latestError(series.real, key);
    const sim = latestError(series.sim, key);
    ctx.fillStyle = REAL_COLOUR;
    ctx.fillText(real === null ? "real —" : `real ${real.toFixed(1)}`, RIGHT - 60, top + 11);
    ctx.fillStyle = SIM_COLOUR;
    ctx.fillText(sim === null ? "sim —" : `sim ${sim.toFixed(1)}`, RIGHT - 4, top + 11);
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
        aria-label="Framing errors x - 60, y - 40 and area - 10 against the step, real and sim, zero dashed"
      />
    </section>
  );
}
