// What the Robot page shows of the live feed, folded from its messages: the robot's
// status, the run shown (the one in progress, or the last one until the next starts),
// its step and outcome, who drives it (the policy, or an operator taking over) and its
// takeovers, and a list of events (run started, safety, takeovers, finished, deploys).
import type { Driver, LiveMessage, LiveStatus, TakeoverLog } from "./liveMessages";

/** The list keeps the newest events only: a long campaign would grow it without end. */
export const MAX_EVENTS = 200;

export type LiveEventKind = "run" | "safety" | "takeover" | "finished" | "deploy" | "robot" | "sim";

export interface LiveEvent {
  /** Increasing, for list keys. */
  id: number;
  /** Date.now() when it arrived. */
  at: number;
  kind: LiveEventKind;
  runId: number | null;
  text: string;
}

export interface LiveView {
  status: LiveStatus | null;
  runId: number | null;
  /** queued, running, finished, stopped or failed. */
  runStatus: string | null;
  start: string | null;
  step: number | null;
  outcome: string | null;
  reason: string;
  totalReward: number | null;
  simTotalReward: number | null;
  /** The sim twin's outcome once its episode ended (it can end before the robot's). */
  simOutcome: string | null;
  /** Who drove the run's latest step; null before its first. */
  driver: Driver | null;
  /** The run's takeovers that ended (from the feed's takeover events, then the run's log). */
  takeovers: TakeoverLog[];
  /** The steps an operator drove (the sum of `takeovers`' steps). */
  operatorSteps: number;
  events: LiveEvent[];
  nextEventId: number;
  /** The id of the last run that finished, so the page can reload what depends on runs. */
  lastFinishedRunId: number | null;
}

export const EMPTY_VIEW: LiveView = {
  status: null,
  runId: null,
  runStatus: null,
  start: null,
  step: null,
  outcome: null,
  reason: "",
  totalReward: null,
  simTotalReward: null,
  simOutcome: null,
  driver: null,
  takeovers: [],
  operatorSteps: 0,
  events: [],
  nextEventId: 1,
  lastFinishedRunId: null,
};

function withEvent(view: LiveView, kind: LiveEventKind, runId: number | null, text: string, now: number): LiveView {
  const events = [...view.events, { id: view.nextEventId, at: now, kind, runId, text }];
  return { ...view, events: events.length > MAX_EVENTS ? events.slice(-MAX_EVENTS) : events, nextEventId: view.nextEventId + 1 };
}

/** A fresh run replaces the one shown: its step and outcome start over, the events stay. */
function newRun(view: LiveView, runId: number, runStatus: string, start: string | null): LiveView {
  return {
    ...view,
    runId,
    runStatus,
    start,
    step: null,
    outcome: null,
    reason: "",
    totalReward: null,
    simTotalReward: null,
    simOutcome: null,
    driver: null,
    takeovers: [],
    operatorSteps: 0,
  };
}

/** The takeover log in words: "2 takeovers: 45 of 300 steps (15%) driven by an operator". */
export function takeoverSummary(takeovers: readonly TakeoverLog[], operatorSteps: number, steps: number | null): string {
  if (takeovers.length === 0) return "no takeovers: the policy drove every step";
  const count = takeovers.length === 1 ? "1 takeover" : `${takeovers.length} takeovers`;
  const share = steps ? ` of ${steps} steps (${Math.round((100 * operatorSteps) / steps)}%)` : " steps";
  return `${count}: ${operatorSteps}${share} driven by an operator`;
}

const HANDED_BACK: Record<string, string> = {
  released: "released",
  stale: "no input for 250 ms",
  run_ended: "the run ended",
};

/** One takeover in words: "steps 11–40 (30 steps, released)". */
export function takeoverText(takeover: TakeoverLog): string {
  const why = HANDED_BACK[takeover.reason] ?? takeover.reason;
  const steps = takeover.steps === 1 ? "1 step" : `${takeover.steps} steps`;
  return `steps ${takeover.started_step}–${takeover.ended_step} (${steps}${why ? `, ${why}` : ""})`;
}

export function deployText(status: Pick<LiveStatus, "deployed_policy_id" | "deploy_status" | "deploy_reason">): string {
  const policy = status.deployed_policy_id === null ? "no policy" : `policy ${status.deployed_policy_id}`;
  const reason = status.deploy_reason ? `: ${status.deploy_reason}` : "";
  return `${policy} ${status.deploy_status}${reason}`;
}

function reward(value: number | null): string {
  return value === null ? "—" : value.toFixed(1);
}

function applyStatus(view: LiveView, status: LiveStatus, now: number): LiveView {
  const before = view.status;
  let next: LiveView = { ...view, status };
  if (before && before.online !== status.online) {
    next = withEvent(next, "robot", null, status.online ? "robot online" : "robot offline", now);
  }
  const deployChanged =
    !before ||
    before.deployed_policy_id !== status.deployed_policy_id ||
    before.deploy_status !== status.deploy_status ||
    before.deploy_reason !== status.deploy_reason;
  if (before && deployChanged) next = withEvent(next, "deploy", null, `deploy: ${deployText(status)}`, now);
  const run = status.run;
  if (run && run.id !== view.runId) {
    next = newRun(next, run.id, run.status, run.start);
    const seed = run.seed === null ? "" : `, seed ${run.seed}`;
    const campaign = run.campaign_id === null ? "" : ` (campaign ${run.campaign_id})`;
    next = withEvent(next, "run", run.id, `run ${run.id} of policy ${run.policy_id} from ${run.start}${seed}${campaign}`, now);
  } else if (run && view.runStatus !== "finished" && view.runStatus !== "stopped" && view.runStatus !== "failed") {
    next = { ...next, runStatus: run.status };
  }
  return next;
}

/** The view after one message; `now` stamps any event it adds. */
export function applyLiveMessage(view: LiveView, message: LiveMessage, now: number): LiveView {
  switch (message.type) {
    case "status":
      return applyStatus(view, message, now);
    case "step": {
      let next = message.run_id === view.runId ? view : newRun(view, message.run_id, "running", null);
      if (message.sim_ended && next.simOutcome === null && message.sim_outcome !== null) {
        next = withEvent(next, "sim", message.run_id, `sim twin ended: ${message.sim_outcome} (step ${message.step})`, now);
      }
      return {
        ...next,
        step: message.step,
        runStatus: next.runStatus === "queued" || next.runStatus === null ? "running" : next.runStatus,
        simOutcome: message.sim_ended ? message.sim_outcome : next.simOutcome,
        driver: message.driver ?? "policy",
      };
    }
    case "takeover": {
      if (message.run_id !== view.runId) return view;
      if (message.event === "start") {
        return withEvent(view, "takeover", message.run_id, `an operator took over at step ${message.step}`, now);
      }
      const takeover: TakeoverLog = {
        started_step: message.step - message.steps + 1,
        ended_step: message.step,
        steps: message.steps,
        reason: message.reason,
      };
      const next = { ...view, takeovers: [...view.takeovers, takeover], operatorSteps: view.operatorSteps + message.steps };
      return withEvent(next, "takeover", message.run_id, `handed back to the policy: ${takeoverText(takeover)}`, now);
    }
    case "safety": {
      const at = message.step === null ? "" : ` at step ${message.step}`;
      const detail = message.detail ? `: ${message.detail}` : "";
      return withEvent(view, "safety", message.run_id, `safety ${message.event}${at}${detail}`, now);
    }
    case "run_finished": {
      let next = message.run_id === view.runId ? view : newRun(view, message.run_id, message.status, null);
      next = {
        ...next,
        runStatus: message.status,
        step: message.steps,
        outcome: message.outcome,
        reason: message.reason,
        totalReward: message.total_reward,
        simTotalReward: message.sim_total_reward,
        lastFinishedRunId: message.run_id,
        // The run's own log, once it ended: it holds a takeover whose end the feed dropped.
        takeovers: message.takeovers ?? next.takeovers,
        operatorSteps: message.operator_steps ?? next.operatorSteps,
        driver: null,
      };
      const why = message.reason ? ` (${message.reason})` : "";
      const text = `run ${message.run_id} ${message.status}: ${message.outcome ?? "no outcome"}${why}, ${message.steps} steps, reward ${reward(message.total_reward)} real / ${reward(message.sim_total_reward)} sim`;
      return withEvent(next, "finished", message.run_id, text, now);
    }
  }
}
