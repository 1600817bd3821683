// Pure helpers of the Robot page: what a robot said it can do, which policies it can run,
// how it shows in the list, and the command that starts its agent.
import type { Policy, Robot } from "../api/types";
import { framedText, notReadyText } from "../training/policyMetrics";

export interface Capabilities {
  /** The tasks it runs (base, full): a policy of another task is refused. */
  tasks: string[];
  /** The starts it runs from (the twin: all of them; a real robot: `here`). */
  starts: string[];
  controlHz: number | null;
}

const strings = (value: unknown): string[] => (Array.isArray(value) ? value.filter((v): v is string => typeof v === "string") : []);

/** The robot's capabilities (its agent's last `hello`; empty before it ever connected). */
export function capabilitiesOf(robot: Pick<Robot, "capabilities">): Capabilities {
  const caps = robot.capabilities ?? {};
  const hz = caps.control_hz;
  return {
    tasks: strings(caps.tasks),
    starts: strings(caps.starts),
    controlHz: typeof hz === "number" && Number.isFinite(hz) ? hz : null,
  };
}

/** The registry's policies this robot can run: those of a task it offers, newest first. */
export function deployablePolicies(policies: readonly Policy[], robot: Pick<Robot, "capabilities">): Policy[] {
  const tasks = new Set(capabilitiesOf(robot).tasks);
  return policies.filter((p) => tasks.has(p.task)).sort((a, b) => b.id - a.id);
}

/** A policy in the deploy picker: "5 · gail · base · seed 0 · framed 95%", and when it is
 * not ready "… · not ready: frames 40% of evaluation shots, below 90%" (the reason says the
 * framed rate, where there is one). */
export function deployOptionLabel(policy: Pick<Policy, "id" | "algo" | "task" | "seed" | "metrics" | "ready" | "readiness">): string {
  const parts = [String(policy.id), policy.algo, policy.task, `seed ${policy.seed}`];
  const notReady = notReadyText(policy);
  if (notReady) parts.push(notReady);
  else parts.push(`framed ${framedText(policy.metrics)}`);
  return parts.join(" · ");
}

/**
 * What pressing Deploy does with this policy: send it, or first ask to confirm (a policy
 * that is not ready), saying why. The server refuses a not-ready policy without `force`
 * (409), so the page asks before it sends `force: true`.
 */
export function deployConfirmation(policy: Pick<Policy, "id" | "ready" | "readiness">): string | null {
  if (policy.ready) return null;
  const why = policy.readiness || "it is not ready";
  return `Policy ${policy.id} is not ready: ${why}. Deploy it anyway?`;
}

/** The start preselected for a run: P3 (the paper's centre start) when offered, else the first. */
export function defaultStart(starts: readonly string[]): string {
  return starts.includes("P3") ? "P3" : (starts[0] ?? "P3");
}

/** POSIX-shell quoting, only where needed: a plain name is copied exactly as typed. */
export function shellQuote(value: string): string {
  if (/^[A-Za-z0-9_.,:/=@%+-]+$/.test(value)) return value;
  return `'${value.replace(/'/g, `'\\''`)}'`;
}

/** The command that starts the robot's agent, to copy onto the robot. */
export function agentCommand(token: string, origin: string, name: string, backend: string): string {
  return `DOLLY_AGENT_TOKEN=${shellQuote(token)} dolly agent --studio ${shellQuote(origin)} --name ${shellQuote(name)} --backend ${shellQuote(backend)}`;
}

/** "3 s ago", "2 min ago", "—": how long since the robot was heard from. */
export function heardAgo(iso: string | null, now: number): string {
  if (!iso) return "never";
  const at = new Date(iso).getTime();
  if (Number.isNaN(at)) return iso;
  const seconds = Math.max(0, Math.round((now - at) / 1000));
  if (seconds < 60) return `${seconds} s ago`;
  if (seconds < 3600) return `${Math.floor(seconds / 60)} min ago`;
  if (seconds < 86_400) return `${Math.floor(seconds / 3600)} h ago`;
  return `${Math.floor(seconds / 86_400)} d ago`;
}

/** Why the robot cannot run now, or null when it can. */
export function whyCannotRun(robot: Pick<Robot, "online" | "deploy_status" | "run_id" | "campaign_running" | "token_revoked">): string | null {
  if (robot.token_revoked) return "its token is revoked: rotate it and restart the agent";
  if (!robot.online) return "the robot is offline: start its agent";
  if (robot.deploy_status !== "ready") return "no policy is ready on it: deploy one first";
  if (robot.campaign_running) return "a sim-to-real campaign is running";
  if (robot.run_id !== null) return `run ${robot.run_id} is in progress`;
  return null;
}

/** The robot as the live feed last said it is: deploys and runs are pushed the moment they
 * change, sooner than the next poll. `online` stays the poll's (the hub decides it from
 * heartbeats, and a silent robot pushes nothing). */
export function withLiveStatus<R extends Pick<Robot, "id" | "deployed_policy_id" | "deploy_status" | "deploy_reason" | "run_id">>(
  robot: R,
  status: { robot_id: number; deployed_policy_id: number | null; deploy_status: string; deploy_reason: string; run: { id: number } | null } | null,
): R {
  if (!status || status.robot_id !== robot.id) return robot;
  return {
    ...robot,
    deployed_policy_id: status.deployed_policy_id,
    deploy_status: status.deploy_status,
    deploy_reason: status.deploy_reason,
    run_id: status.run?.id ?? null,
  };
}
