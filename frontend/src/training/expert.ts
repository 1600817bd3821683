// The scripted expert's evaluation, for scale: a policy's return means little alone
// ("-74.6"), beside the expert's on the same task ("expert 14.6") it reads at once. An
// expert figure exists once an eval job of the expert ran (`dolly experiment` queues one;
// so does POST /api/jobs with kind "eval" and a task): its summary is in the job's
// artifacts (worker/jobs.py, `run_eval`).
import type { Job } from "../api/types";

export interface ExpertFigure {
  task: string;
  meanReturn: number;
  stdReturn: number | null;
  /** The eval job it came from. */
  jobId: number;
  /** The scripted operator model it drove with ("steady", ...). */
  operator: string;
}

function record(value: unknown): Record<string, unknown> | null {
  return value !== null && typeof value === "object" && !Array.isArray(value) ? (value as Record<string, unknown>) : null;
}

const finite = (value: unknown): number | null => (typeof value === "number" && Number.isFinite(value) ? value : null);

/** The expert's figure of one finished job, or null for any other job. */
export function expertFigure(job: Job): ExpertFigure | null {
  if (job.kind !== "eval" || job.status !== "succeeded" || job.config["expert"] !== true) return null;
  const task = job.config["task"];
  const overall = record(record(job.artifacts["metrics"])?.["overall"]);
  const meanReturn = finite(overall?.["mean_return"]);
  if (typeof task !== "string" || meanReturn === null) return null;
  const operator = job.config["operator"];
  return {
    task,
    meanReturn,
    stdReturn: finite(overall?.["std_return"]),
    jobId: job.id,
    operator: typeof operator === "string" ? operator : "steady",
  };
}

/** The newest expert figure of each task among `jobs` (any order). */
export function expertFigures(jobs: readonly Job[]): ReadonlyMap<string, ExpertFigure> {
  const figures = new Map<string, ExpertFigure>();
  for (const job of jobs) {
    const figure = expertFigure(job);
    const seen = figure && figures.get(figure.task);
    if (figure && (!seen || figure.jobId > seen.jobId)) figures.set(figure.task, figure);
  }
  return figures;
}

/** "the scripted expert (steady operator, job 12): 14.63 ± 0.40 on base". */
export function expertText(figure: ExpertFigure): string {
  const spread = figure.stdReturn === null ? "" : ` ± ${figure.stdReturn.toFixed(2)}`;
  return `the scripted expert (${figure.operator} operator, job ${figure.jobId}): ${figure.meanReturn.toFixed(2)}${spread} on ${figure.task}`;
}
