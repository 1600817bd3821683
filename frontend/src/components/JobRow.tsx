import type { Job } from "../api/types";
import { useBlocked } from "../auth/useAuth";
import { routeHref } from "../router";
import { canCancel, jobInfo } from "../training/jobInfo";
import { currentPhase, jobEtaText, phaseFraction, phaseText } from "../training/phase";
import { percent } from "../training/progress";
import { shortDate } from "./format";

/** Clicks on the row's own controls must not also open the detail panel. */
function fromControl(target: EventTarget | null): boolean {
  return target instanceof Element && target.closest("input, select, button, a, textarea, label") !== null;
}

export function JobRow({
  job,
  now,
  active,
  onOpen,
  onCancel,
}: {
  job: Job;
  /** The clock the ETA is computed against (the time of the last poll). */
  now: number;
  active: boolean;
  onOpen: (job: Job) => void;
  onCancel: (job: Job) => void;
}) {
  const info = jobInfo(job);
  const progress = Math.min(1, Math.max(0, job.progress));
  const cancelling = job.cancel_requested && (job.status === "queued" || job.status === "running");
  const blocked = useBlocked("operator");
  const phase = currentPhase(job);
  const phaseDone = phase ? phaseFraction(phase) : null;
  return (
    <tr
      data-testid="job-row"
      data-job-id={job.id}
      data-status={job.status}
      class={`status-${job.status} ${active ? "active" : ""}`}
      onClick={(e) => {
        if (!fromControl(e.target)) onOpen(job);
      }}
    >
      <td class="num">{job.id}</td>
      <td title={shortDate(job.created_at)}>{info.algo}</td>
      <td>{info.task ?? "—"}</td>
      <td class="num col-secondary" data-testid="job-dataset">
        {info.datasetVersion ?? "—"}
      </td>
      <td class="num col-secondary">{info.seed ?? "—"}</td>
      <td>
        <span class={`job-status ${job.status}`} data-testid="job-status">
          {job.status}
        </span>
        {cancelling && <span class="muted small-text"> cancelling…</span>}
      </td>
      <td>
        <div
          class="progress"
          data-testid="job-progress"
          role="progressbar"
          aria-valuemin={0}
          aria-valuemax={100}
          aria-valuenow={Math.floor(progress * 100)}
          title={`${job.timesteps_done.toLocaleString("en-US")}${info.totalTimesteps ? ` of ${info.totalTimesteps.toLocaleString("en-US")}` : ""} steps`}
        >
          <div class="progress-bar" style={{ width: `${progress * 100}%` }} />
          <span class="progress-text">{percent(progress)}</span>
        </div>
        {phase && (
          // The phase under way, and its own progress (the bar above counts training steps).
          <div class="job-phase" data-testid="job-phase" data-phase={phase.name} title={phaseText(phase)}>
            <span>{phaseText(phase, false)}</span>
            {phaseDone !== null && (
              <div
                class="phase-bar"
                role="progressbar"
                aria-label={phaseText(phase)}
                aria-valuemin={0}
                aria-valuemax={100}
                aria-valuenow={Math.floor(phaseDone * 100)}
              >
                <div style={{ width: `${phaseDone * 100}%` }} />
              </div>
            )}
          </div>
        )}
      </td>
      <td class="num nowrap" data-testid="job-eta">
        {jobEtaText(job, now)}
      </td>
      <td class="num col-secondary">{job.attempts}</td>
      <td class="mono small-text col-secondary" data-testid="job-worker">
        {job.worker_id ?? "—"}
      </td>
      <td>
        {job.policy_id !== null ? (
          <a href={routeHref("policies", { policy: job.policy_id })} data-testid="job-policy">
            policy {job.policy_id}
          </a>
        ) : (
          "—"
        )}
      </td>
      <td class="job-error-cell">
        {job.error && (
          <span class="bad" data-testid="job-error" title={job.error}>
            {job.error}
          </span>
        )}
      </td>
      <td class="job-actions">
        {(job.status === "queued" || job.status === "running") && (
          <button
            type="button"
            class="small danger"
            data-testid="job-cancel"
            disabled={!canCancel(job) || blocked !== null}
            title={blocked ? `cancelling ${blocked}` : cancelling ? "cancel requested: the worker stops at its next check" : "cancel this job"}
            onClick={() => onCancel(job)}
          >
            Cancel
          </button>
        )}
      </td>
    </tr>
  );
}
