import { useEffect, useMemo, useState } from "preact/hooks";
import { ApiError } from "../api/client";
import { listPolicies, showRollouts } from "../api/training";
import type { Algo, Job, Policy, PolicyList, Task } from "../api/types";
import { ImprovePanel } from "../components/ImprovePanel";
import { PolicyComparison } from "../components/PolicyComparison";
import { PolicyRow } from "../components/PolicyRow";
import { FRAMING_HELP, JERK_HELP, RETURN_HELP, exportHelp } from "../components/metricHelp";
import { useExpertFigures } from "../training/useExpertFigures";
import { rememberRollouts } from "../components/shownRollouts";
import { ALGOS, ALGO_LABELS, TASKS } from "../training/jobRequests";
import { navigate, routeQuery } from "../router";

/** The starts a "view rollouts" run drives from: the paper's three canonical ones. */
const ROLLOUT_STARTS = ["left", "centre", "right"];
const LIMIT = 500;

/** The table's columns: their headings, and for the technical ones what they mean. */
const COLUMNS: readonly { label: string; help?: string }[] = [
  { label: "" },
  { label: "id" },
  { label: "algo" },
  { label: "task" },
  { label: "seed" },
  { label: "steps" },
  { label: "dataset" },
  { label: "ready" },
  { label: "framed", help: "Evaluation shots completed with the subject centred at the end" },
  { label: "completed", help: "Evaluation shots that reached the target size, centred or not" },
  { label: "return ± std", help: RETURN_HELP },
  { label: "area error", help: FRAMING_HELP.area },
  { label: "x off-centre", help: FRAMING_HELP.x },
  { label: "y off-centre", help: FRAMING_HELP.y },
  { label: "jerk", help: JERK_HELP },
  { label: "export", help: exportHelp(null) },
  { label: "created" },
  { label: "downloads" },
  { label: "" },
];

function message(error: unknown): string {
  return error instanceof Error ? error.message : String(error);
}

/** "#/policies?policy=5" (a job's policy link) → 5. */
function linkedPolicy(): number | null {
  const id = Number(routeQuery(location.hash).get("policy"));
  return Number.isInteger(id) && id > 0 ? id : null;
}

export function PoliciesPage() {
  const [task, setTask] = useState<"" | Task>("");
  const [algo, setAlgo] = useState<"" | Algo>("");
  const [list, setList] = useState<PolicyList | null>(null);
  const [loading, setLoading] = useState(true);
  const [loadError, setLoadError] = useState<ApiError | null>(null);
  const [reload, setReload] = useState(0);
  // Selected policies by id, kept whole so a filter change does not drop them from the comparison.
  const [selected, setSelected] = useState<ReadonlyMap<number, Policy>>(new Map());
  const [comparing, setComparing] = useState(false);
  const [busy, setBusy] = useState<number | null>(null);
  const [actionError, setActionError] = useState<string | null>(null);
  const [linked, setLinked] = useState<number | null>(linkedPolicy);
  const [improving, setImproving] = useState<Policy | null>(null);
  const [queued, setQueued] = useState<{ job: Job; policy: Policy } | null>(null);
  const experts = useExpertFigures();

  useEffect(() => {
    const onHash = () => setLinked(linkedPolicy());
    window.addEventListener("hashchange", onHash);
    return () => window.removeEventListener("hashchange", onHash);
  }, []);

  useEffect(() => {
    const controller = new AbortController();
    setLoading(true);
    listPolicies({ ...(task ? { task } : {}), ...(algo ? { algo } : {}), limit: LIMIT }, controller.signal)
      .then((result) => {
        setList(result);
        setLoadError(null);
      })
      .catch((e: unknown) => {
        if (!controller.signal.aborted) setLoadError(e instanceof ApiError ? e : new ApiError(message(e), 0));
      })
      .finally(() => {
        if (!controller.signal.aborted) setLoading(false);
      });
    return () => controller.abort();
  }, [task, algo, reload]);

  // Bring a linked policy into view once it is in the table.
  useEffect(() => {
    if (linked === null || !list) return;
    document.querySelector(`[data-testid="policy-row"][data-policy-id="${linked}"]`)?.scrollIntoView({ block: "center" });
  }, [linked, list]);

  const items = list?.items ?? [];
  const linkedMissing = linked !== null && list !== null && !loading && !items.some((p) => p.id === linked);

  const select = (policy: Policy, on: boolean) =>
    setSelected((prev) => {
      const next = new Map(prev);
      if (on) next.set(policy.id, policy);
      else next.delete(policy.id);
      return next;
    });

  const rollouts = async (policy: Policy) => {
    setBusy(policy.id);
    setActionError(null);
    try {
      const result = await showRollouts(policy.id, ROLLOUT_STARTS);
      rememberRollouts({ policy, starts: ROLLOUT_STARTS, rollouts: result.rollouts });
      navigate("3d");
    } catch (e) {
      if (e instanceof ApiError && e.status === 409) {
        // The viewer is not running: the server's reason says how to start it.
        setActionError(`Cannot show rollouts in 3D: ${e.message}`);
      } else {
        setActionError(`Could not run policy ${policy.id} in the simulator: ${message(e)}`);
      }
    } finally {
      setBusy(null);
    }
  };

  // Columns in id order, newest policies to the right, whatever order they were ticked in.
  const selection = useMemo(() => [...selected.values()].sort((a, b) => a.id - b.id), [selected]);

  return (
    <div class="policies">
      <div class="filters">
        <label>
          task
          <select data-testid="policy-filter-task" value={task} onChange={(e) => setTask(e.currentTarget.value as "" | Task)}>
            <option value="">any</option>
            {TASKS.map((t) => (
              <option key={t} value={t}>
                {t}
              </option>
            ))}
          </select>
        </label>
        <label>
          algorithm
          <select data-testid="policy-filter-algo" value={algo} onChange={(e) => setAlgo(e.currentTarget.value as "" | Algo)}>
            <option value="">any</option>
            {ALGOS.map((a) => (
              <option key={a} value={a}>
                {ALGO_LABELS[a]}
              </option>
            ))}
          </select>
        </label>
        <button
          type="button"
          class="primary"
          data-testid="policy-compare"
          disabled={selected.size === 0}
          title={selected.size === 0 ? "tick the policies to compare" : undefined}
          onClick={() => setComparing(true)}
        >
          Compare {selected.size > 0 ? `${selected.size} selected` : "selected"}
        </button>
        {selected.size > 0 && (
          <button
            type="button"
            class="small"
            data-testid="policy-clear-selection"
            onClick={() => {
              setSelected(new Map());
              setComparing(false);
            }}
          >
            Clear selection
          </button>
        )}
      </div>
      {busy !== null && (
        <div class="notice ok" role="status" data-testid="policy-rollouts-busy">
          Running policy {busy} from the {ROLLOUT_STARTS.join(", ")} starts in the simulator…
        </div>
      )}
      {actionError && (
        <div class="notice error" role="alert" data-testid="policy-error">
          {actionError}
        </div>
      )}
      {loadError && (
        <div class="banner banner-unreachable" role="alert" data-testid="policies-error">
          {loadError.unreachable ? "Server unreachable — the policies could not be loaded." : `Could not load the policies: ${loadError.message}`}{" "}
          <button type="button" class="small" onClick={() => setReload((n) => n + 1)}>
            Retry
          </button>
        </div>
      )}
      {linkedMissing && (
        <div class="notice error" data-testid="policy-link-missing">
          Policy {linked} is not in this list{task || algo ? " (check the filters)" : ""}.
        </div>
      )}
      {queued && (
        <div class="notice ok" role="status" data-testid="policy-improve-queued">
          Queued improve job {queued.job.id} for policy {queued.policy.id}: follow it on the <a href="#/train">Train page</a>; the
          new policy appears here when it is done.
        </div>
      )}
      {improving && (
        <ImprovePanel
          key={improving.id}
          policy={improving}
          onClose={() => setImproving(null)}
          onQueued={(job) => {
            setQueued({ job, policy: improving });
            setImproving(null);
          }}
        />
      )}
      {/* Live: ticking another policy while comparing adds its column. */}
      {comparing && selection.length > 0 && <PolicyComparison policies={selection} experts={experts} onClose={() => setComparing(false)} />}
      <div class="list-header">
        <span data-testid="policy-total">{list === null ? "—" : `${list.total} polic${list.total === 1 ? "y" : "ies"}`}</span>
        {loading && <span class="muted"> · loading…</span>}
        <span class="pager">
          <button type="button" class="small" data-testid="policies-refresh" onClick={() => setReload((n) => n + 1)}>
            Refresh
          </button>
        </span>
      </div>
      <div class="table-wrap">
        <table class="demos policies-table">
          <thead>
            <tr>
              {COLUMNS.map((c, i) => (
                <th key={i}>{c.help ? <abbr title={c.help}>{c.label}</abbr> : c.label}</th>
              ))}
            </tr>
          </thead>
          <tbody>
            {items.map((policy) => (
              <PolicyRow
                key={policy.id}
                policy={policy}
                selected={selected.has(policy.id)}
                highlighted={policy.id === linked}
                busy={busy !== null}
                expert={experts.get(policy.task)}
                onSelect={select}
                onRollouts={(p) => void rollouts(p)}
                columns={COLUMNS.length}
                onImprove={(p) => {
                  setQueued(null);
                  setImproving(p);
                }}
              />
            ))}
          </tbody>
        </table>
        {list && items.length === 0 && !loadError && (
          <div class="empty" data-testid="policies-empty">
            {task || algo ? (
              "No policies match these filters."
            ) : (
              <>
                No policies yet: train one on the <a href="#/train">Train page</a> (pick a dataset, then one click).
              </>
            )}
          </div>
        )}
      </div>
    </div>
  );
}
