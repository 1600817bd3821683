import { useEffect, useRef } from "preact/hooks";
import { type FramingSample, HISTORY_MS, teleop } from "../teleop/client";
import { TARGET } from "../teleop/protocol";
import { scale } from "./geometry";

const WIDTH = 480;
const HEIGHT = 210;

interface Strip {
  key: "x" | "y" | "area";
  label: string;
  target: number;
  range: (samples: readonly FramingSample[]) => [number, number];
  colour: string;
}

const STRIPS: Strip[] = [
  { key: "x", label: "x", target: TARGET.x, range: () => [0, 120], colour: "#4fc3f7" },
  { key: "y", label: "y", target: TARGET.y, range: () => [0, 80], colour: "#aed581" },
  {
    key: "area",
    label: "area %",
    target: TARGET.area,
    // Area grows from ~2 to the target 10 and past it when too close: scale to what is seen.
    range: (samples) => [0, Math.max(15, ...samples.map((s) => s.area * 1.1))],
    colour: "#ffb74d",
  },
];

/** Draw the last 10 s of framing: three strips (x, y, area) with the targets dashed. */
export function drawFraming(ctx: CanvasRenderingContext2D, samples: readonly FramingSample[], now: number): void {
  ctx.clearRect(0, 0, WIDTH, HEIGHT);
  const stripHeight = HEIGHT / STRIPS.length;
  const left = 44;
  const right = WIDTH - 6;
  ctx.font = "11px system-ui, sans-serif";
  STRIPS.forEach((strip, i) => {
    const top = i * stripHeight + 6;
    const bottom = (i + 1) * stripHeight - 6;
    const [lo, hi] = strip.range(samples);
    ctx.strokeStyle = "#333a44";
    ctx.setLineDash([]);
    ctx.strokeRect(left, top, right - left, bottom - top);
    ctx.fillStyle = "#9aa4b2";
    ctx.fillText(strip.label, 4, top + 12);
    ctx.fillText(String(Math.round(hi)), 4, top + 24);
    const ty = scale(strip.target, lo, hi, bottom, top);
    ctx.strokeStyle = "#e0e0e0";
    ctx.setLineDash([4, 4]);
    ctx.beginPath();
    ctx.moveTo(left, ty);
    ctx.lineTo(right, ty);
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.strokeStyle = strip.colour;
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    let pen = false;
    for (const sample of samples) {
      if (!sample.visible) {
        pen = false; // a gap where the subject is out of frame
        continue;
      }
      const px = scale(sample.at, now - HISTORY_MS, now, left, right);
      const py = scale(Math.min(hi, Math.max(lo, sample[strip.key])), lo, hi, bottom, top);
      if (pen) ctx.lineTo(px, py);
      else ctx.moveTo(px, py);
      pen = true;
    }
    ctx.stroke();
    ctx.lineWidth = 1;
  });
}

export function FramingPlot() {
  const canvas = useRef<HTMLCanvasElement>(null);
  useEffect(() => {
    const ctx = canvas.current?.getContext("2d");
    if (!ctx) return;
    let frame = 0;
    const loop = () => {
      drawFraming(ctx, teleop.history, performance.now());
      frame = requestAnimationFrame(loop);
    };
    frame = requestAnimationFrame(loop);
    return () => cancelAnimationFrame(frame);
  }, []);
  return (
    <section class="panel plot">
      <h3>Framing, last 10 s</h3>
      <canvas
        ref={canvas}
        width={WIDTH}
        height={HEIGHT}
        data-testid="framing-plot"
        aria-label="Framing x, y and area over the last 10 seconds, targets dashed"
      />
    </section>
  );
}
