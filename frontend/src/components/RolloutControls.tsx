import { useEffect, useState } from "preact/hooks";
import { errorMessage } from "../api/client";
import { listPolicies } from "../api/training";
import type { Policy } from "../api/types";
import { teleop } from "../teleop/client";
import type { Start } from "../teleop/protocol";
import { TAKEOVER_HINT, canRollOut, choosePolicy, policyOptionLabel } from "../teleop/rollout";
import { usePolling } from "./usePolling";

/** The picker lists this many policies, newest first (the registry's order). */
const POLICY_LIMIT = 200;
/** A policy a training job registers while the page is open shows up within this long. */
const REFRESH_MS = 15_000;

/**
 * "Run a policy": pick a registered policy (any task: the session switches to its task)
 * and run it from the take's start as a recorded take that you can take over.
 */
export function RolloutControls({ start, operator, canStart }: { start: Start; operator: string; canStart: boolean }) {
  const [policies, setPolicies] = useState<Policy[] | null>(null);
  const [loadError, setLoadError] = useState<string | null>(null);
  const [chosen, setChosen] = useState<number | null>(null);

  const load = async () => {
    try {
      const list = (await listPolicies({ limit: POLICY_LIMIT })).items;
      setPolicies(list);
      setChosen((current) => choosePolicy(list, current));
      setLoadError(null);
    } catch (e) {
      setLoadError(errorMessage(e));
    }
  };
  useEffect(() => {
    void load();
  }, []);
  usePolling(load, REFRESH_MS, true);

  const none = policies !== null && policies.length === 0;
  const noneRunnable = policies !== null && policies.length > 0 && !policies.some(canRollOut);
  return (
    <div class="rollout" data-testid="rollout-controls">
      <h4>Run a policy</h4>
      <div class="row">
        <label class="grow">
          Policy
          <select
            data-testid="rollout-policy"
            value={chosen === null ? "" : String(chosen)}
            disabled={!canStart || policies === null || none}
            onChange={(e) => setChosen(Number(e.currentTarget.value) || null)}
          >
            {none && <option value="">no policy registered</option>}
            {(policies ?? []).map((p) => (
              <option key={p.id} value={String(p.id)} disabled={!canRollOut(p)}>
                {policyOptionLabel(p)}
              </option>
            ))}
          </select>
        </label>
        <button
          type="button"
          class="primary"
          data-testid="rollout-start"
          disabled={!canStart || chosen === null}
          title={`From start ${start}; the policy drives, you may take over`}
          onClick={() => teleop.rollout(chosen, start, operator)}
        >
          Run policy
        </button>
      </div>
      {loadError ? (
        <div class="notice error" role="alert" data-testid="rollout-load-error">
          Could not list the policies: {loadError}
        </div>
      ) : none ? (
        <p class="muted" data-testid="rollout-hint">
          No policy is registered yet: train one on the <a href="#/train">Train</a> page and it is listed here.
        </p>
      ) : noneRunnable ? (
        <p class="muted" data-testid="rollout-hint">
          No registered policy has an exported ONNX file yet: a rollout runs the exported policy.
        </p>
      ) : (
        <p class="muted" data-testid="rollout-hint">
          The policy drives a recorded take from start {start}. {TAKEOVER_HINT}.
        </p>
      )}
    </div>
  );
}
