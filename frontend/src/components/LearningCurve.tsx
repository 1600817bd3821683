import { useEffect, useRef } from "preact/hooks";
import { scale } from "./geometry";
import { type CurveSpec, type Series, axisSteps, axisValue, lastValue, plotBounds } from "../training/series";

const WIDTH = 460;
const HEIGHT = 170;
const PAD = { left: 48, right: 8, top: 18, bottom: 20 };

/** One learning curve: value against timesteps, a line per series, the latest values in the legend. */
export function drawCurve(
  ctx: CanvasRenderingContext2D,
  series: readonly Series[],
  range: [number, number] | undefined,
  emptyText: string,
): void {
  ctx.clearRect(0, 0, WIDTH, HEIGHT);
  ctx.fillStyle = "#161a20";
  ctx.fillRect(0, 0, WIDTH, HEIGHT);
  ctx.font = "11px system-ui, sans-serif";
  const left = PAD.left;
  const right = WIDTH - PAD.right;
  const top = PAD.top;
  const bottom = HEIGHT - PAD.bottom;
  const bounds = plotBounds(series, range);
  if (!bounds) {
    ctx.fillStyle = "#8b95a3";
    ctx.fillText(emptyText, left + 8, (top + bottom) / 2);
    return;
  }
  const [x0, x1] = bounds.x;
  const [y0, y1] = bounds.y;
  const px = (x: number) => scale(x, x0, x1, left, right);
  const py = (y: number) => scale(y, y0, y1, bottom, top);

  // Three horizontal grid lines with their values, the x extent below.
  ctx.lineWidth = 1;
  ctx.strokeStyle = "#2a313b";
  ctx.fillStyle = "#8b95a3";
  ctx.textAlign = "right";
  for (const f of [0, 0.5, 1]) {
    const value = y0 + f * (y1 - y0);
    const y = Math.round(py(value)) + 0.5;
    ctx.beginPath();
    ctx.moveTo(left, y);
    ctx.lineTo(right, y);
    ctx.stroke();
    ctx.fillText(axisValue(value, y1 - y0), left - 4, y + 4);
  }
  ctx.textAlign = "left";
  ctx.fillText("0", left, HEIGHT - 6);
  ctx.textAlign = "right";
  ctx.fillText(`${axisSteps(x1)} steps`, right, HEIGHT - 6);

  let legendX = right;
  for (const s of [...series].reverse()) {
    const last = lastValue(s);
    const text = `${s.label} ${last === null ? "—" : axisValue(last, y1 - y0)}`;
    ctx.fillStyle = s.colour;
    ctx.fillText(text, legendX, 12);
    legendX -= ctx.measureText(text).width + 14;
  }
  ctx.textAlign = "left";

  for (const s of series) {
    ctx.strokeStyle = s.colour;
    ctx.fillStyle = s.colour;
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    s.points.forEach(([x, y], i) => (i === 0 ? ctx.moveTo(px(x), py(y)) : ctx.lineTo(px(x), py(y))));
    ctx.stroke();
    // A lone point draws no line: a dot, so the first report is visible at once.
    if (s.points.length === 1) {
      const [x, y] = s.points[0]!;
      ctx.beginPath();
      ctx.arc(px(x), py(y), 2.5, 0, Math.PI * 2);
      ctx.fill();
    }
  }
  ctx.lineWidth = 1;
}

export function LearningCurve({ curve, series, live }: { curve: CurveSpec; series: readonly Series[]; live: boolean }) {
  const canvas = useRef<HTMLCanvasElement>(null);
  useEffect(() => {
    const element = canvas.current;
    const ctx = element?.getContext("2d");
    if (!element || !ctx) return;
    // Draw at the screen's pixel density, so the lines and text stay sharp.
    const dpr = Math.max(1, Math.round(window.devicePixelRatio || 1));
    if (element.width !== WIDTH * dpr) {
      element.width = WIDTH * dpr;
      element.height = HEIGHT * dpr;
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    // A finished job with no points never reported this (BC has no success rate).
    drawCurve(ctx, series, curve.range, live ? "no points yet" : "not reported by this job");
  }, [series, curve, live]);
  const points = series.reduce((n, s) => n + s.points.length, 0);
  return (
    <figure class="curve">
      <figcaption>{curve.title}</figcaption>
      <canvas
        ref={canvas}
        width={WIDTH}
        height={HEIGHT}
        data-testid={curve.testid}
        data-points={points}
        aria-label={`${curve.title} against timesteps: ${series.map((s) => s.label).join(", ")}`}
      />
    </figure>
  );
}
