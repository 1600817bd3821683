import { useEffect, useRef, useState } from "preact/hooks";
import { ApiError, trajectoryUrl } from "../api/client";
import { getDemo } from "../api/library";
import type { DemoDetail as Detail, DemoSeries } from "../api/types";
import { FRAME, TARGET } from "../teleop/protocol";
import { TARGET_BOX, indexAt, scale, sketchBounds, subjectBox, subjectMoves, subjectPath } from "./geometry";
import { framingText, jerkText, num, pctText, shortDate } from "./format";
import { JERK_HELP } from "./metricHelp";
import { outlierVerdict } from "../library/outliers";
import { shotTargetArea, shotTitle } from "../teleop/shots";
import { CameraPathMenu } from "./CameraPathMenu";
import { PlayDemoIn3d } from "./PlayIn3d";

const FRAME_SCALE = 3; // the 120 x 80 frame drawn at 360 x 240 CSS pixels
const PATH_SIZE = 240;

function drawFrame(ctx: CanvasRenderingContext2D, series: DemoSeries, i: number, targetArea: number): void {
  const { width, height } = FRAME;
  ctx.fillStyle = "#161a20";
  ctx.fillRect(0, 0, width, height);
  ctx.lineWidth = 1;
  ctx.strokeStyle = "#2c343f"; // rule of thirds, on pixel centres so they stay one pixel thin
  for (const f of [1 / 3, 2 / 3]) {
    const x = Math.round(width * f) + 0.5;
    const y = Math.round(height * f) + 0.5;
    ctx.beginPath();
    ctx.moveTo(x, 0);
    ctx.lineTo(x, height);
    ctx.moveTo(0, y);
    ctx.lineTo(width, y);
    ctx.stroke();
  }
  ctx.setLineDash([2, 2]);
  ctx.strokeStyle = "#e0e0e0";
  const target = targetArea === TARGET.area ? TARGET_BOX : subjectBox(TARGET.x, TARGET.y, targetArea); // the shot's
  ctx.strokeRect(target.left, target.top, target.width, target.height);
  ctx.setLineDash([]);
  const x = series.x[i];
  const y = series.y[i];
  const area = series.area[i];
  if (x != null && y != null && area != null) {
    const box = subjectBox(x, y, area);
    ctx.fillStyle = "rgba(255, 87, 34, 0.35)";
    ctx.strokeStyle = "#ff5722";
    ctx.lineWidth = 1;
    ctx.fillRect(box.left, box.top, box.width, box.height);
    ctx.strokeRect(box.left, box.top, box.width, box.height);
    ctx.fillStyle = "#ff5722";
    ctx.fillRect(x - 0.75, y - 0.75, 1.5, 1.5);
  } else {
    ctx.fillStyle = "#9aa4b2";
    ctx.font = "6px system-ui, sans-serif";
    ctx.fillText("subject out of frame", 4, 8);
  }
}

function drawPath(ctx: CanvasRenderingContext2D, series: DemoSeries, i: number): void {
  const size = PATH_SIZE;
  ctx.fillStyle = "#161a20";
  ctx.fillRect(0, 0, size, size);
  // The subject is in the picture, so the path reads as "towards the subject"; it stands
  // where the demo had it at this step (a follow's subject walks), not at the origin.
  const subject = subjectPath(series);
  const bounds = sketchBounds(series);
  const px = (x: number) => scale(x, bounds.minX, bounds.maxX, 8, size - 8);
  const py = (y: number) => scale(y, bounds.minY, bounds.maxY, size - 8, 8); // north up
  if (subjectMoves(subject)) {
    ctx.strokeStyle = "rgba(255, 87, 34, 0.45)"; // its walk, fainter than the robot's path
    ctx.lineWidth = 1;
    ctx.beginPath();
    subject.forEach((p, k) => (k === 0 ? ctx.moveTo(px(p.x), py(p.y)) : ctx.lineTo(px(p.x), py(p.y))));
    ctx.stroke();
  }
  const here = subject[i] ?? { x: 0, y: 0 };
  ctx.fillStyle = "#ff5722";
  ctx.beginPath();
  ctx.arc(px(here.x), py(here.y), 5, 0, Math.PI * 2);
  ctx.fill();
  ctx.strokeStyle = "#4fc3f7";
  ctx.lineWidth = 1.5;
  ctx.beginPath();
  let pen = false;
  series.robot_x.forEach((x, k) => {
    const y = series.robot_y[k];
    if (x == null || y == null) {
      pen = false;
      return;
    }
    if (pen) ctx.lineTo(px(x), py(y));
    else ctx.moveTo(px(x), py(y));
    pen = true;
  });
  ctx.stroke();
  const x = series.robot_x[i];
  const y = series.robot_y[i];
  const yaw = series.robot_yaw[i];
  if (x != null && y != null) {
    ctx.fillStyle = "#ffffff";
    ctx.beginPath();
    ctx.arc(px(x), py(y), 4, 0, Math.PI * 2);
    ctx.fill();
    if (yaw != null) {
      ctx.strokeStyle = "#ffffff";
      ctx.beginPath();
      ctx.moveTo(px(x), py(y));
      ctx.lineTo(px(x) + Math.cos(yaw) * 14, py(y) - Math.sin(yaw) * 14);
      ctx.stroke();
    }
  }
  ctx.lineWidth = 1;
}

export function DemoDetailPanel({ demoId, onClose }: { demoId: number; onClose: () => void }) {
  const [detail, setDetail] = useState<Detail | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [time, setTime] = useState(0);
  const [playing, setPlaying] = useState(false);
  const frameCanvas = useRef<HTMLCanvasElement>(null);
  const pathCanvas = useRef<HTMLCanvasElement>(null);

  useEffect(() => {
    const controller = new AbortController();
    setDetail(null);
    setError(null);
    setPlaying(false);
    setTime(0);
    getDemo(demoId, controller.signal)
      .then(setDetail)
      .catch((e: unknown) => {
        if (!controller.signal.aborted) setError(e instanceof ApiError ? e.message : String(e));
      });
    return () => controller.abort();
  }, [demoId]);

  const series = detail?.series;
  const times = series?.time_s ?? [];
  const end = times[times.length - 1] ?? 0;
  const index = Math.max(0, indexAt(times, time));

  useEffect(() => {
    if (!series) return;
    const f = frameCanvas.current?.getContext("2d");
    const p = pathCanvas.current?.getContext("2d");
    if (f) drawFrame(f, series, index, shotTargetArea(detail?.shot ?? "dolly_in"));
    if (p) drawPath(p, series, index);
  }, [series, index]);

  // Playback runs in real time from the current position; the loop keeps its own
  // clock in a ref so that it never depends on when a state update is applied.
  const clock = useRef(0);
  clock.current = time;
  useEffect(() => {
    if (!playing) return;
    let frame = 0;
    let last = performance.now();
    const tick = (now: number) => {
      const next = Math.min(end, clock.current + (now - last) / 1000);
      last = now;
      clock.current = next;
      setTime(next);
      if (next >= end) setPlaying(false);
      else frame = requestAnimationFrame(tick);
    };
    frame = requestAnimationFrame(tick);
    return () => cancelAnimationFrame(frame);
  }, [playing, end]);

  const togglePlay = () => {
    if (!playing && time >= end) {
      clock.current = 0;
      setTime(0);
    }
    setPlaying(!playing);
  };

  return (
    <aside class="panel detail" data-testid="demo-detail" data-detail-id={demoId}>
      <header>
        <h3>Demo {demoId}</h3>
        <button type="button" class="small" data-testid="detail-close" onClick={onClose} title={`Close demo ${demoId}'s detail`}>
          Close
        </button>
      </header>
      {error && (
        <div class="notice error" role="alert" data-testid="detail-error">
          {error}
        </div>
      )}
      {!detail && !error && <div class="muted">Loading…</div>}
      {detail && series && (
        <>
          <div class="detail-meta">
            {detail.task} · <span data-testid="detail-shot">{shotTitle(detail.shot)}</span> · {detail.start} · {detail.operator || "no operator"} · {shortDate(detail.created_at)} ·{" "}
            {detail.success ? "success" : "no success"} · {detail.length} steps · path {num(detail.path_length_m, 1)} m ·{" "}
            <abbr title={JERK_HELP}>jerk</abbr> {jerkText(detail.jerk)}
            {outlierVerdict(detail) && (
              <p class={detail.outlier ? "outlier-verdict flagged" : "outlier-verdict"} data-testid="detail-outlier">
                {outlierVerdict(detail)}
              </p>
            )}
            {detail.notes && <p class="notes">{detail.notes}</p>}
          </div>
          <div class="detail-canvases">
            <figure>
              <canvas
                ref={frameCanvas}
                width={FRAME.width}
                height={FRAME.height}
                style={{ width: `${FRAME.width * FRAME_SCALE}px`, height: `${FRAME.height * FRAME_SCALE}px` }}
                data-testid="detail-frame-canvas"
                aria-label="Schematic camera frame: subject box and the dashed target box"
              />
              <figcaption data-testid="detail-framing">
                subject: {framingText(series.x[index], series.y[index], series.area[index])} (target: centred,{" "}
                {pctText(shotTargetArea(detail.shot))} of the frame)
              </figcaption>
            </figure>
            <figure>
              <canvas
                ref={pathCanvas}
                width={PATH_SIZE}
                height={PATH_SIZE}
                data-testid="detail-path-canvas"
                aria-label="Top-down path of the robot; the subject is the orange dot, its walk the faint orange line"
              />
              <figcaption>
                path (top-down, subject in orange) · speed {num(series.speed[index], 2)} m/s
              </figcaption>
            </figure>
          </div>
          <div class="row">
            <button type="button" class="primary" data-testid="detail-play" onClick={togglePlay} disabled={times.length === 0}>
              {playing ? "Pause" : "Play"}
            </button>
            <input
              type="range"
              data-testid="detail-scrub"
              min={0}
              max={end}
              step={0.01}
              value={time}
              aria-label="playback position"
              onInput={(e) => {
                setPlaying(false);
                setTime(Number(e.currentTarget.value));
              }}
            />
            <span class="mono" data-testid="detail-time">
              {time.toFixed(1)} / {end.toFixed(1)} s
            </span>
          </div>
          {detail.status === "saved" && <PlayDemoIn3d demo={{ id: demoId, task: detail.task, start: detail.start }} />}
          {detail.status === "saved" && (
            <a href={trajectoryUrl(demoId)} download data-testid="detail-download">
              Download trajectory (.npz)
            </a>
          )}
          {detail.status === "saved" && <CameraPathMenu source={{ kind: "demo", id: demoId }} />}
        </>
      )}
    </aside>
  );
}
