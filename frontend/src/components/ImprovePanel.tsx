import { useEffect, useState } from "preact/hooks";
import { createJob, listCorrectionDatasets } from "../api/training";
import type { Job, Policy } from "../api/types";
import { useBlocked } from "../auth/useAuth";
import {
  type CorrectionDataset,
  DEFAULT_IMPROVE_METHOD,
  IMPROVE_METHOD_LABELS,
  type ImproveMethod,
  correctionDatasetLabel,
  defaultCorrectionDataset,
  improveRequest,
  methodsFor,
} from "../training/improve";

function message(error: unknown): string {
  return error instanceof Error ? error.message : String(error);
}

/** Queue an improve job of `policy`: choose the corrected rollouts' dataset version and the method. */
export function ImprovePanel({ policy, onQueued, onClose }: { policy: Policy; onQueued: (job: Job) => void; onClose: () => void }) {
  const [datasets, setDatasets] = useState<CorrectionDataset[] | null>(null);
  const [version, setVersion] = useState<number | null>(null);
  const [method, setMethod] = useState<ImproveMethod>(DEFAULT_IMPROVE_METHOD);
  const [busy, setBusy] = useState(false);
  const [error, setError] = useState<string | null>(null);
  const blocked = useBlocked("operator");
  const methods = methodsFor(policy.algo);

  useEffect(() => {
    const controller = new AbortController();
    listCorrectionDatasets(policy.id, controller.signal)
      .then((list) => {
        setDatasets(list.items);
        setVersion(defaultCorrectionDataset(list.items));
      })
      .catch((e: unknown) => {
        if (!controller.signal.aborted) setError(`Could not load the datasets: ${message(e)}`);
      });
    return () => controller.abort();
  }, [policy.id]);

  const submit = async () => {
    if (version === null) return;
    setBusy(true);
    setError(null);
    try {
      onQueued(await createJob(improveRequest(policy.id, version, method)));
    } catch (e) {
      setError(`Could not queue the improve job: ${message(e)}`);
    } finally {
      setBusy(false);
    }
  };

  const empty = datasets !== null && datasets.length === 0;
  return (
    <section class="panel comparison" data-testid="improve-panel" data-policy-id={policy.id}>
      <header>
        <h3>Improve policy {policy.id} with corrections</h3>
        <button type="button" class="small" data-testid="improve-close" onClick={onClose}>
          Close
        </button>
      </header>
      <p class="muted small-text">
        Learns from the steps a person drove when they took over from a policy (HG-DAgger), together with this policy's own
        demos. The new policy is evaluated and registered with this one as its parent.
      </p>
      <form
        class="row"
        onSubmit={(e) => {
          e.preventDefault();
          void submit();
        }}
      >
        <label>
          corrections
          <select
            data-testid="improve-dataset"
            value={version === null ? "" : String(version)}
            disabled={datasets === null || empty}
            onChange={(e) => setVersion(e.currentTarget.value === "" ? null : Number(e.currentTarget.value))}
          >
            {datasets === null && <option value="">loading…</option>}
            {empty && <option value="">no {policy.task} datasets</option>}
            {(datasets ?? []).map((d) => (
              <option key={d.version_id} value={String(d.version_id)}>
                {correctionDatasetLabel(d)}
              </option>
            ))}
          </select>
        </label>
        <label>
          method
          <select data-testid="improve-method" value={method} onChange={(e) => setMethod(e.currentTarget.value as ImproveMethod)}>
            {methods.map((m) => (
              <option key={m} value={m}>
                {IMPROVE_METHOD_LABELS[m]}
              </option>
            ))}
          </select>
        </label>
        <button
          type="submit"
          data-testid="improve-submit"
          disabled={busy || version === null || blocked !== null}
          title={blocked ? `improving a policy ${blocked}` : undefined}
        >
          Queue improve job
        </button>
      </form>
      {empty && (
        <p class="muted" data-testid="improve-no-datasets">
          Make a dataset of the corrected rollouts first (Library: filter “corrected”, then save a dataset).
        </p>
      )}
      {error && (
        <div class="notice error" role="alert" data-testid="improve-error">
          {error}
        </div>
      )}
    </section>
  );
}
