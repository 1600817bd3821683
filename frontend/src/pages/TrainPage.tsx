import { useEffect, useState } from "preact/hooks";
import { ApiError } from "../api/client";
import { cancelJob, createJob, listDatasets, listJobs } from "../api/training";
import type { Dataset, Job } from "../api/types";
import { JobDetail } from "../components/JobDetail";
import { JobRow } from "../components/JobRow";
import { TrainForm } from "../components/TrainForm";
import { usePolling } from "../components/usePolling";
import { DEFAULT_TRAIN_FORM, type SubmitMode, type TrainForm as Form, buildRequests } from "../training/jobRequests";
import { anyActive } from "../training/progress";

const POLL_MS = 2000;
/** The table shows the newest jobs; older ones stay in the API. */
const JOB_LIMIT = 100;

/** `secondary`: left out while a job's detail is open beside the table (the panel says them),
 * so that the table fits and its Cancel buttons stay in view. */
const COLUMNS: readonly { label: string; secondary?: boolean }[] = [
  { label: "id" },
  { label: "algo" },
  { label: "task" },
  { label: "dataset", secondary: true },
  { label: "seed", secondary: true },
  { label: "status" },
  { label: "progress" },
  { label: "ETA" },
  { label: "attempts", secondary: true },
  { label: "worker", secondary: true },
  { label: "policy" },
  { label: "error" },
  { label: "" },
];

function message(error: unknown): string {
  return error instanceof Error ? error.message : String(error);
}

export function TrainPage() {
  const [form, setForm] = useState<Form>(DEFAULT_TRAIN_FORM);
  const [datasets, setDatasets] = useState<Dataset[] | null>(null);
  const [datasetsError, setDatasetsError] = useState<string | null>(null);
  const [jobs, setJobs] = useState<Job[] | null>(null);
  const [total, setTotal] = useState<number | null>(null);
  const [now, setNow] = useState(() => Date.now());
  const [loadError, setLoadError] = useState<ApiError | null>(null);
  const [submitError, setSubmitError] = useState<string | null>(null);
  const [jobsError, setJobsError] = useState<string | null>(null);
  const [notice, setNotice] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);
  const [detailId, setDetailId] = useState<number | null>(null);

  useEffect(() => {
    const controller = new AbortController();
    listDatasets(controller.signal)
      .then((list) => {
        setDatasets(list.items);
        setDatasetsError(null);
        // Preselect the first dataset, so the one-click buttons are one click.
        const first = list.items[0];
        if (first) setForm((f) => (f.datasetVersion === null ? { ...f, datasetVersion: first.version_id } : f));
      })
      .catch((e: unknown) => {
        if (!controller.signal.aborted) setDatasetsError(message(e));
      });
    return () => controller.abort();
  }, []);

  const loadJobs = async () => {
    try {
      const list = await listJobs({ limit: JOB_LIMIT });
      setJobs(list.items);
      setTotal(list.total);
      setNow(Date.now());
      setLoadError(null);
    } catch (e) {
      setLoadError(e instanceof ApiError ? e : new ApiError(message(e), 0));
    }
  };

  useEffect(() => void loadJobs(), []);
  usePolling(loadJobs, POLL_MS, jobs !== null && anyActive(jobs));

  const submit = async (mode: SubmitMode) => {
    setSubmitError(null);
    setNotice(null);
    const built = buildRequests(form, mode);
    if (!built.ok) {
      setSubmitError(built.error);
      return;
    }
    setBusy(true);
    const queued: Job[] = [];
    try {
      // One after another: a request the server refuses would refuse its siblings too.
      for (const request of built.requests) queued.push(await createJob(request));
      setNotice(`Queued job${queued.length === 1 ? "" : "s"} ${queued.map((j) => j.id).join(", ")}`);
      const first = queued[0];
      if (first) setDetailId(first.id);
    } catch (e) {
      const done = queued.length > 0 ? ` (queued ${queued.map((j) => j.id).join(", ")} before it)` : "";
      setSubmitError(`Could not queue the job: ${message(e)}${done}`);
    } finally {
      setBusy(false);
      await loadJobs();
    }
  };

  const cancel = async (job: Job) => {
    setJobsError(null);
    try {
      const changed = await cancelJob(job.id);
      setJobs((list) => list && list.map((j) => (j.id === changed.id ? changed : j)));
    } catch (e) {
      setJobsError(`Could not cancel job ${job.id}: ${message(e)}`);
    }
    await loadJobs();
  };

  const items = jobs ?? [];
  const detail = detailId === null ? undefined : items.find((j) => j.id === detailId);

  return (
    <div class="train">
      <TrainForm form={form} datasets={datasets} datasetsError={datasetsError} busy={busy} onChange={setForm} onSubmit={(m) => void submit(m)} />
      {submitError && (
        <div class="notice error" role="alert" data-testid="train-error">
          {submitError}
        </div>
      )}
      {notice && (
        <div class="notice ok" role="status" data-testid="train-notice">
          {notice}
        </div>
      )}
      {jobsError && (
        <div class="notice error" role="alert" data-testid="jobs-error">
          {jobsError}
        </div>
      )}
      {loadError && (
        <div class="banner banner-unreachable" role="alert" data-testid="jobs-load-error">
          {loadError.unreachable ? "Server unreachable — the jobs could not be loaded." : `Could not load the jobs: ${loadError.message}`}{" "}
          <button type="button" class="small" onClick={() => void loadJobs()}>
            Retry
          </button>
        </div>
      )}
      <div class="list-header">
        <span data-testid="job-total">{total === null ? "—" : `${total} job${total === 1 ? "" : "s"}`}</span>
        {total !== null && total > items.length && <span class="muted"> · the newest {items.length}</span>}
        {anyActive(items) && <span class="muted"> · updating every {POLL_MS / 1000} s</span>}
        <span class="pager">
          <button type="button" class="small" data-testid="jobs-refresh" onClick={() => void loadJobs()}>
            Refresh
          </button>
        </span>
      </div>
      <div class={`library-body ${detail ? "with-detail wide-detail" : ""}`}>
        <div class="table-wrap">
          <table class={`demos jobs ${detail ? "compact" : ""}`}>
            <thead>
              <tr>
                {COLUMNS.map((c, i) => (
                  <th key={i} class={c.secondary ? "col-secondary" : undefined}>
                    {c.label}
                  </th>
                ))}
              </tr>
            </thead>
            <tbody>
              {items.map((job) => (
                <JobRow
                  key={job.id}
                  job={job}
                  now={now}
                  active={job.id === detailId}
                  onOpen={(j) => setDetailId(j.id)}
                  onCancel={(j) => void cancel(j)}
                />
              ))}
            </tbody>
          </table>
          {jobs && items.length === 0 && !loadError && (
            <div class="empty" data-testid="jobs-empty">
              {datasets && datasets.length === 0 ? (
                <>
                  No jobs yet, and no dataset to train on: make one in the <a href="#/library">Library</a> (tick the takes, then
                  Make a dataset).
                </>
              ) : (
                <>
                  No jobs yet: pick a dataset above and press Train GAIL on this dataset (quick). A <code>dolly worker</code>{" "}
                  process runs the jobs (<code>dolly up</code> starts one).
                </>
              )}
            </div>
          )}
        </div>
        {detail && <JobDetail key={detail.id} job={detail} onClose={() => setDetailId(null)} onCancel={(j) => void cancel(j)} />}
      </div>
    </div>
  );
}
