import { useEffect, useRef, useState } from "preact/hooks";
import { ApiError, errorMessage } from "../api/client";
import { cancelCampaign, getCampaign, startCampaign } from "../api/robots";
import type { Campaign, Robot } from "../api/types";
import { usePolling } from "./usePolling";
import { useBlocked } from "../auth/useAuth";

const POLL_MS = 2000;
/** The paper's plan: 3 runs from each of P1, P3, P5, then 75 from random starts. */
const DEFAULT_RUNS_PER_START = 3;
const DEFAULT_RANDOM_RUNS = 75;

function count(text: string, max: number): number | null {
  const n = Number(text);
  return Number.isInteger(n) && n >= 0 && n <= max ? n : null;
}

interface Props {
  robot: Robot;
  /** Called when a campaign ends (the report has new runs). */
  onFinished: () => void;
}

/** A sim-to-real campaign on the robot: start it, watch its progress, cancel it. */
export function Sim2RealCampaign({ robot, onFinished }: Props) {
  const [perStart, setPerStart] = useState(String(DEFAULT_RUNS_PER_START));
  const [random, setRandom] = useState(String(DEFAULT_RANDOM_RUNS));
  const [campaign, setCampaign] = useState<Campaign | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);
  const blocked = useBlocked("admin");
  const why = blocked ? `campaigns: ${blocked}` : undefined;

  // The last status seen, to tell when a running campaign ends (its runs are in the report).
  const lastStatus = useRef<string | null>(null);

  // The robot says whether it has run a campaign since the studio started (campaign_id):
  // before its first there is nothing to ask for (the API would answer 404).
  const hasCampaign = robot.campaign_id !== null || robot.campaign_running;
  const load = async () => {
    if (!hasCampaign) return;
    try {
      const next = await getCampaign(robot.id);
      if (lastStatus.current === "running" && next.status !== "running") onFinished();
      lastStatus.current = next.status;
      setCampaign(next);
    } catch (e) {
      // 404: the studio restarted since the robot's list was fetched. Not an error, a state.
      if (e instanceof ApiError && e.status === 404) setCampaign(null);
      else setError(`Could not load the campaign: ${errorMessage(e)}`);
    }
  };

  useEffect(() => {
    setCampaign(null);
    setError(null);
  }, [robot.id]);
  // A campaign started elsewhere (another tab, the API) shows up with the robot's next poll.
  useEffect(() => void load(), [robot.id, robot.campaign_id]);
  // Also while the robot says one runs (a campaign started elsewhere shows up too).
  usePolling(load, POLL_MS, campaign?.status === "running" || robot.campaign_running);

  const runsPerStart = count(perStart, 100);
  const randomRuns = count(random, 1000);
  const valid = runsPerStart !== null && randomRuns !== null && runsPerStart + randomRuns > 0;
  const running = campaign?.status === "running";

  const start = async () => {
    if (!valid) return;
    setBusy(true);
    setError(null);
    try {
      const started = await startCampaign(robot.id, { runs_per_start: runsPerStart, random_runs: randomRuns });
      lastStatus.current = started.status;
      setCampaign(started);
    } catch (e) {
      setError(`Could not start the campaign: ${errorMessage(e)}`);
    } finally {
      setBusy(false);
    }
  };

  const cancel = async () => {
    setBusy(true);
    setError(null);
    try {
      setCampaign(await cancelCampaign(robot.id));
    } catch (e) {
      setError(`Could not cancel the campaign: ${errorMessage(e)}`);
    } finally {
      setBusy(false);
      void load();
    }
  };

  const done = campaign?.runs_done ?? 0;
  const total = campaign?.runs_total ?? 0;
  const pct = total > 0 ? (100 * done) / total : 0;
  return (
    <section class="panel robot-campaign">
      <h3>Sim-to-real campaign</h3>
      <div class="row">
        <label title="Runs from each of P1 (left), P3 (centre) and P5 (right)">
          runs per start
          <input class="narrow" type="number" min={0} max={100} data-testid="campaign-runs-per-start" value={perStart} onInput={(e) => setPerStart(e.currentTarget.value)} />
        </label>
        <label title="Runs from random starts, for the success rate">
          random runs
          <input class="narrow" type="number" min={0} max={1000} data-testid="campaign-random-runs" value={random} onInput={(e) => setRandom(e.currentTarget.value)} />
        </label>
        <button type="button" class="primary" data-testid="campaign-start" disabled={busy || running || !valid || why !== undefined} title={why} onClick={() => void start()}>
          Start campaign
        </button>
        {running && (
          <button type="button" class="danger" data-testid="campaign-cancel" disabled={busy || why !== undefined} title={why} onClick={() => void cancel()}>
            Cancel
          </button>
        )}
      </div>
      {!valid && <p class="bad small-text">runs per start 0 to 100 and random runs 0 to 1000, at least one run in all</p>}
      {campaign && (
        <div class="campaign-progress" data-testid="campaign-progress" data-status={campaign.status}>
          <div class="progress wide" role="progressbar" aria-valuemin={0} aria-valuemax={total} aria-valuenow={done}>
            <div class="progress-bar" style={{ width: `${pct}%` }} />
            <span class="progress-text">
              {done} / {total} runs
            </span>
          </div>
          <span class={`job-status ${campaign.status === "finished" ? "succeeded" : campaign.status}`}>{campaign.status}</span>
          <span class="muted small-text">
            campaign {campaign.id} · policy {campaign.policy_id} · seed {campaign.seed}
            {campaign.current_run_id !== null && ` · run ${campaign.current_run_id} now`}
          </span>
          {campaign.error && <div class="notice error">{campaign.error}</div>}
        </div>
      )}
      {!campaign && !hasCampaign && (
        <p class="muted small-text" data-testid="campaign-none">
          No campaign yet on {robot.name}: deploy a ready policy, then start one to fill the sim-to-real report.
        </p>
      )}
      {error && (
        <div class="notice error" role="alert" data-testid="campaign-error">
          {error}
        </div>
      )}
    </section>
  );
}
