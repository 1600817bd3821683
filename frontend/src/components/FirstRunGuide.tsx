import { useEffect, useState } from "preact/hooks";
import { listDemos } from "../api/client";
import { listRobots } from "../api/robots";
import { listDatasets, listJobs, listPolicies } from "../api/training";
import { ROUTE_LABELS, type Route, routeHref } from "../router";
import { type StudioProgress, currentStep, guideSteps } from "./firstRun";
import { teleop } from "../teleop/client";
import { usePolling } from "./usePolling";

/** The guide follows the studio while a page is open (a take saved, a job finished). */
const POLL_MS = 10_000;
const FOLDED_KEY = "dolly.guide.folded";

function storedFolded(): boolean {
  try {
    return localStorage.getItem(FOLDED_KEY) === "1";
  } catch {
    return false;
  }
}

/** What the studio holds, from the API: a handful of one-row pages and their totals. */
async function loadProgress(signal?: AbortSignal): Promise<StudioProgress> {
  const [takes, datasets, policies, running, queued, robots] = await Promise.all([
    listDemos({ source: "teleop", status: "saved", limit: 1 }, signal),
    listDatasets(signal),
    listPolicies({ limit: 1 }, signal),
    listJobs({ status: "running", limit: 1 }, signal),
    listJobs({ status: "queued", limit: 1 }, signal),
    listRobots(signal),
  ]);
  return {
    takes: takes.total,
    datasets: datasets.total,
    policies: policies.total,
    training: running.total + queued.total,
    deployed: robots.items.some((r) => r.deployed_policy_id !== null && r.deploy_status === "ready"),
  };
}

/**
 * The four steps from a first take to a policy on the robot, at the top of the pages of
 * that path until the last is done: which are done, where the filmmaker is, and what to
 * do next (with a link to the page it is done on). It can be folded to one line.
 */
export function FirstRunGuide({ route }: { route: Route }) {
  const [progress, setProgress] = useState<StudioProgress | null>(null);
  const [folded, setFolded] = useState(storedFolded);

  const refresh = async () => {
    try {
      setProgress(await loadProgress());
    } catch {
      // The pages say when the studio cannot be reached; the guide waits for the next try.
    }
  };
  // Again on every page change, and when a take is saved: what was just done shows at once.
  const [saveStatus, setSaveStatus] = useState(() => teleop.getState().saveStatus);
  useEffect(() => teleop.subscribe((state) => setSaveStatus(state.saveStatus)), []); // same value: no render
  useEffect(() => void refresh(), [route, saveStatus]);
  const steps = progress && guideSteps(progress);
  const current = steps && currentStep(steps);
  usePolling(refresh, POLL_MS, current !== null);

  if (!steps || !current) return null;
  const number = steps.indexOf(current) + 1;
  const fold = (next: boolean) => {
    setFolded(next);
    try {
      localStorage.setItem(FOLDED_KEY, next ? "1" : "0");
    } catch {
      // private mode: folded for this page only
    }
  };
  const goThere =
    route === current.route ? null : (
      <a href={routeHref(current.route)} data-testid="guide-go">
        Go to {ROUTE_LABELS[current.route]}
      </a>
    );

  if (folded) {
    return (
      <section class="guide folded" data-testid="first-run-guide" data-step={current.id} aria-label="Getting started">
        <span>
          Getting started: step {number} of {steps.length}, {current.title.toLowerCase()}.
        </span>{" "}
        {goThere}{" "}
        <button type="button" class="small" data-testid="guide-unfold" onClick={() => fold(false)}>
          Show the steps
        </button>
      </section>
    );
  }
  return (
    <section class="guide" data-testid="first-run-guide" data-step={current.id} aria-label="Getting started">
      <header>
        <h2>Getting started</h2>
        <span class="muted">
          step {number} of {steps.length}
        </span>
        <button type="button" class="small" data-testid="guide-fold" onClick={() => fold(true)}>
          Fold the guide
        </button>
      </header>
      <ol class="guide-steps">
        {steps.map((step, i) => {
          const state = step === current ? "current" : step.done ? "done" : "todo";
          return (
            <li key={step.id} class={`guide-step ${state}`} data-testid="guide-step" data-step={step.id} data-state={state} aria-current={state === "current" ? "step" : undefined}>
              <span class="guide-number">{i + 1}</span>
              <a href={routeHref(step.route)}>{step.title}</a>
              <span class="guide-status">
                {state === "done" ? "done" : state === "current" ? "you are here" : "to do"} · {step.status}
              </span>
              {route === step.route && <span class="guide-page">this page</span>}
            </li>
          );
        })}
      </ol>
      <p class="guide-next" data-testid="guide-next">
        <strong>Next:</strong> {current.next} {goThere}
      </p>
    </section>
  );
}
