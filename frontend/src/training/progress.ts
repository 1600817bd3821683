// A job's progress as the table shows it: percentage, ETA, whether it is still live.
import type { Job, JobStatus } from "../api/types";

const ACTIVE: readonly string[] = ["queued", "running"] satisfies JobStatus[];

/** Queued or running: the job can still change (so the page keeps polling it). */
export function isActive(status: string): boolean {
  return ACTIVE.includes(status);
}

export function anyActive(jobs: readonly Pick<Job, "status">[]): boolean {
  return jobs.some((job) => isActive(job.status));
}

/**
 * An API timestamp in ms since the epoch. The API writes UTC with a "Z"; one without
 * any offset is read as UTC too (JavaScript would read it as local time).
 */
export function parseTime(iso: string | null | undefined): number | null {
  if (!iso) return null;
  const zoned = /(Z|[+-]\d\d:?\d\d)$/i.test(iso) ? iso : `${iso}Z`;
  const ms = Date.parse(zoned);
  return Number.isNaN(ms) ? null : ms;
}

/**
 * Seconds left of a running job, extrapolating its average rate so far:
 * elapsed x (1 - p) / p. Null until there is progress to extrapolate from (and for
 * jobs that are not running). `started_at` is the first start, so a job resumed after
 * a worker died counts its dead time in the rate: the estimate errs long.
 */
export function etaSeconds(job: Pick<Job, "status" | "progress" | "started_at">, nowMs: number): number | null {
  if (job.status !== "running") return null;
  const started = parseTime(job.started_at);
  const p = job.progress;
  if (started === null || !Number.isFinite(p) || p <= 0) return null;
  if (p >= 1) return 0;
  // The browser's clock may run behind the server's: never a negative elapsed time.
  const elapsed = Math.max(0, (nowMs - started) / 1000);
  return (elapsed * (1 - p)) / p;
}

/** 42 → "42 s", 200 → "3 min 20 s", 7500 → "2 h 05 min". */
export function formatDuration(seconds: number): string {
  const s = Math.max(0, Math.round(seconds));
  if (s < 60) return `${s} s`;
  const minutes = Math.floor(s / 60);
  if (minutes < 60) return `${minutes} min ${String(s % 60).padStart(2, "0")} s`;
  const hours = Math.floor(minutes / 60);
  return `${hours} h ${String(minutes % 60).padStart(2, "0")} min`;
}

/** The ETA cell: "—" until there is progress; "finishing…" once training is done (export, evaluation). */
export function etaText(job: Pick<Job, "status" | "progress" | "started_at">, nowMs: number): string {
  const eta = etaSeconds(job, nowMs);
  if (eta === null) return "—";
  if (eta === 0) return "finishing…";
  return `~${formatDuration(eta)}`;
}

/** 0.4231 → "42%" (clamped: a bar never overflows). */
export function percent(progress: number): string {
  const p = Number.isFinite(progress) ? Math.min(1, Math.max(0, progress)) : 0;
  return `${Math.floor(p * 100)}%`;
}
