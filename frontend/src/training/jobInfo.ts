// What the table shows of a job, read from its stored config (free-form JSON in the
// spec: app.jobs.train.TrainConfig for train jobs, a smaller dict for eval jobs).
import type { Job } from "../api/types";

export interface JobInfo {
  /** gail | ppo | bc | td3, or the kind ("eval") for jobs that train nothing. */
  algo: string;
  task: string | null;
  datasetVersion: number | null;
  seed: number | null;
  totalTimesteps: number | null;
}

const str = (value: unknown) => (typeof value === "string" ? value : null);
const int = (value: unknown) => (typeof value === "number" && Number.isFinite(value) ? value : null);

export function jobInfo(job: Pick<Job, "kind" | "config">): JobInfo {
  const c = job.config;
  if (job.kind === "improve") {
    // app.jobs.improve.ImproveConfig: its learner is `method`, its data the corrections'
    // version (the task is the parent policy's, not stored with the job).
    const method = str(c["method"]);
    return {
      algo: method ? `improve (${method})` : "improve",
      task: null,
      datasetVersion: int(c["dataset_version_id"]),
      seed: int(c["seed"]),
      totalTimesteps: method === "gail" ? int(c["gail_timesteps"]) : null,
    };
  }
  return {
    algo: str(c["algo"]) ?? job.kind,
    task: str(c["task"]),
    datasetVersion: int(c["dataset_version"]),
    seed: int(c["seed"]),
    totalTimesteps: int(c["total_timesteps"]),
  };
}

/** Only queued and running jobs can be cancelled (the server answers 409 to the rest). */
export function canCancel(job: Pick<Job, "status" | "cancel_requested">): boolean {
  return (job.status === "queued" || job.status === "running") && !job.cancel_requested;
}
