// A running job's phase as the Jobs page shows it: "evaluating 40/100 episodes", with the
// phase's own progress and ETA (JobPublic.phase, written by the worker's JobContext.phase).
import type { Job, JobPhase, JobPhaseName } from "../api/types";
import { etaText, formatDuration, parseTime } from "./progress";

const PHASE_WORDS: Record<JobPhaseName, string> = {
  loading_demos: "loading demos",
  warm_start: "warm start (BC)",
  training: "training",
  choosing: "choosing the best policy",
  exporting: "exporting",
  evaluating: "evaluating",
};

/** The phase to show for a job: only a running job is in one (a finished job keeps its last). */
export function currentPhase(job: Pick<Job, "status" | "phase">): JobPhase | null {
  return job.status === "running" ? (job.phase ?? null) : null;
}

/** Done / total of a counted phase, clamped to 0..1; null for an uncounted one (training counts in the job's own progress). */
export function phaseFraction(phase: JobPhase): number | null {
  if (phase.total === null || phase.total <= 0) return null;
  return Math.min(1, Math.max(0, phase.done / phase.total));
}

/** "evaluating 40/100 episodes" ("evaluating 40/100" without the unit), "loading demos 3/6", "exporting". */
export function phaseText(phase: JobPhase, withUnit = true): string {
  const words = PHASE_WORDS[phase.name] ?? String(phase.name).replace(/_/g, " ");
  if (phaseFraction(phase) === null) return words;
  const unit = withUnit && phase.unit && !words.endsWith(phase.unit) ? ` ${phase.unit}` : "";
  return `${words} ${phase.done.toLocaleString("en-US")}/${(phase.total ?? 0).toLocaleString("en-US")}${unit}`;
}

/**
 * Seconds left of a counted phase, extrapolating its rate since it began, as the job's
 * own ETA does; null for an uncounted phase or before its first count.
 */
export function phaseEtaSeconds(phase: JobPhase, nowMs: number): number | null {
  const fraction = phaseFraction(phase);
  const started = parseTime(phase.started_at);
  if (fraction === null || started === null || fraction <= 0) return null;
  if (fraction >= 1) return 0;
  const elapsed = Math.max(0, (nowMs - started) / 1000);
  return (elapsed * (1 - fraction)) / fraction;
}

/**
 * The ETA cell: while training, the job's ETA (etaText); in a later phase, that phase's
 * own ("—" when it is not counted), where a job without phases says "finishing…".
 */
export function jobEtaText(job: Pick<Job, "status" | "progress" | "started_at" | "phase">, nowMs: number): string {
  const phase = currentPhase(job);
  if (phase === null || phase.name === "training") return etaText(job, nowMs);
  const left = phaseEtaSeconds(phase, nowMs);
  return left === null || left === 0 ? "—" : `~${formatDuration(left)}`;
}
