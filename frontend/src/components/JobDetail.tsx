import { useEffect, useMemo, useRef, useState } from "preact/hooks";
import { getJobLogs, getJobMetrics } from "../api/training";
import type { Job, LogLine, MetricPoint } from "../api/types";
import { useBlocked } from "../auth/useAuth";
import { canCancel, jobInfo } from "../training/jobInfo";
import { currentPhase, phaseText } from "../training/phase";
import { isActive } from "../training/progress";
import { curveSeries, curvesFor } from "../training/series";
import { LearningCurve } from "./LearningCurve";
import { usePolling } from "./usePolling";

const POLL_MS = 2000;
/** The log panel keeps the newest lines only (a 1M-step run logs a few hundred). */
const MAX_LOG_LINES = 2000;

function message(error: unknown): string {
  return error instanceof Error ? error.message : String(error);
}

function logTime(iso: string): string {
  const date = new Date(iso);
  return Number.isNaN(date.getTime()) ? iso : date.toLocaleTimeString([], { hour12: false });
}

/** The log's tracebacks (JobQueue.fail writes a failure's at debug level): kept behind "details". */
const isTrace = (line: LogLine) => line.level === "debug";

/** A job's learning curves and log, following both while the job is live. */
export function JobDetail({ job, onClose, onCancel }: { job: Job; onClose: () => void; onCancel: (job: Job) => void }) {
  const [points, setPoints] = useState<MetricPoint[]>([]);
  const [lines, setLines] = useState<LogLine[]>([]);
  const [error, setError] = useState<string | null>(null);
  const after = useRef(0);
  const logBox = useRef<HTMLPreElement>(null);
  const stickToBottom = useRef(true);
  const live = isActive(job.status);
  const info = jobInfo(job);
  const phase = currentPhase(job);
  const blocked = useBlocked("operator");
  const cancelling = job.cancel_requested && live;

  // The parent keys this panel by job id, so another job starts afresh; a poll still on
  // its way when the panel closes must not write into it.
  const mounted = useRef(true);
  useEffect(() => () => void (mounted.current = false), []);

  const fetchBoth = async (signal?: AbortSignal) => {
    const id = job.id;
    try {
      // The metrics have no `after`: each poll reads the whole (small) curve again.
      const [metrics, newLines] = await Promise.all([getJobMetrics(id, signal), getJobLogs(id, after.current, signal)]);
      if (signal?.aborted || !mounted.current) return;
      setPoints(metrics.points);
      if (newLines.length > 0) {
        after.current = Math.max(after.current, ...newLines.map((l) => l.id));
        setLines((prev) => {
          const known = new Set(prev.map((l) => l.id));
          return [...prev, ...newLines.filter((l) => !known.has(l.id))].slice(-MAX_LOG_LINES);
        });
      }
      setError(null);
    } catch (e) {
      if (!signal?.aborted && mounted.current) setError(message(e));
    }
  };

  // Once on opening, and once more when the job ends (its last points and log lines).
  useEffect(() => {
    const controller = new AbortController();
    void fetchBoth(controller.signal);
    return () => controller.abort();
  }, [job.id, live]);
  usePolling(() => fetchBoth(), POLL_MS, live);

  // Follow the log like `tail -f`, unless the reader has scrolled up to read.
  useEffect(() => {
    const box = logBox.current;
    if (box && stickToBottom.current) box.scrollTop = box.scrollHeight;
  }, [lines]);

  const trace = useMemo(() => lines.filter(isTrace).pop() ?? null, [lines]);
  const curves = useMemo(() => curvesFor(info.algo).map((curve) => ({ curve, series: curveSeries(points, curve) })), [points, info.algo]);

  return (
    <aside class="panel detail job-detail" data-testid="job-detail" data-job-id={job.id}>
      <header>
        <h2>
          Job {job.id} <span class="muted">· {info.algo} {info.task ?? ""} · {job.status}</span>
        </h2>
        <span class="header-buttons">
          {live && (
            <button
              type="button"
              class="small danger"
              data-testid="job-detail-cancel"
              disabled={!canCancel(job) || blocked !== null}
              title={blocked ? `cancelling ${blocked}` : cancelling ? "cancel requested: the worker stops at its next check" : "cancel this job"}
              onClick={() => onCancel(job)}
            >
              {cancelling ? "Cancelling…" : "Cancel"}
            </button>
          )}
          <button type="button" class="small" data-testid="job-detail-close" onClick={onClose}>
            Close
          </button>
        </span>
      </header>
      <div class="detail-meta">
        {job.timesteps_done.toLocaleString("en-US")}
        {info.totalTimesteps ? ` / ${info.totalTimesteps.toLocaleString("en-US")}` : ""} steps · {points.length} metric point
        {points.length === 1 ? "" : "s"}
        {live && " · following"}
      </div>
      {phase && (
        <div class="detail-phase" data-testid="job-detail-phase">
          now: {phaseText(phase)}
        </div>
      )}
      {job.status === "failed" && job.error && (
        <div class="job-failure" data-testid="job-failure">
          <p class="notice error" role="alert" data-testid="job-failure-sentence">
            {job.error}
          </p>
          {trace && (
            <details data-testid="job-failure-details">
              <summary>details</summary>
              <pre class="job-trace" data-testid="job-failure-trace">
                {trace.message}
              </pre>
            </details>
          )}
        </div>
      )}
      {error && (
        <div class="notice error" role="alert" data-testid="job-detail-error">
          {error}
        </div>
      )}
      <div class="curves">
        {curves.map(({ curve, series }) => (
          <LearningCurve key={curve.testid} curve={curve} series={series} live={live} />
        ))}
      </div>
      <h3>Log</h3>
      <pre
        class="job-log"
        data-testid="job-log"
        ref={logBox}
        onScroll={(e) => {
          const box = e.currentTarget;
          stickToBottom.current = box.scrollHeight - box.scrollTop - box.clientHeight < 24;
        }}
      >
        {lines.length === 0
          ? "no log lines yet"
          : lines.map((line) =>
              isTrace(line) ? (
                <details key={line.id} class="log-line log-debug" data-log-id={line.id}>
                  <summary>
                    <span class="muted">{logTime(line.created_at)}</span> details
                  </summary>
                  <div class="log-trace">{line.message}</div>
                </details>
              ) : (
                <div key={line.id} class={`log-line log-${line.level}`} data-log-id={line.id}>
                  <span class="muted">{logTime(line.created_at)}</span> {line.level !== "info" && <b>{line.level} </b>}
                  {line.message}
                </div>
              ),
            )}
      </pre>
    </aside>
  );
}
