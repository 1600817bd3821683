import { describe, expect, it } from "vitest";
import type { Policy } from "../api/types";
import {
  agentCommand,
  capabilitiesOf,
  defaultStart,
  deployConfirmation,
  deployOptionLabel,
  deployablePolicies,
  heardAgo,
  shellQuote,
  whyCannotRun,
  withLiveStatus,
} from "./robots";

const policy = (id: number, task: string) => ({ id, task, algo: "ppo" }) as Policy;
const TWIN = { tasks: ["base"], control_hz: 30, starts: ["P1", "P2", "P3", "random"] };

describe("agentCommand", () => {
  it("is the exact command to paste on the robot", () => {
    expect(agentCommand("abc_DEF-123", "http://127.0.0.1:8000", "rosie", "twin")).toBe(
      "DOLLY_AGENT_TOKEN=abc_DEF-123 dolly agent --studio http://127.0.0.1:8000 --name rosie --backend twin",
    );
  });

  it("quotes what the shell would split or expand", () => {
    expect(shellQuote("rosie 2")).toBe("'rosie 2'");
    expect(shellQuote("it's")).toBe("'it'\\''s'");
    expect(shellQuote("$HOME")).toBe("'$HOME'");
    expect(agentCommand("t", "http://h", "my robot", "ros2")).toContain("--name 'my robot' --backend ros2");
  });
});

describe("capabilities", () => {
  it("reads what the agent said, and nothing before it ever connected", () => {
    expect(capabilitiesOf({ capabilities: TWIN })).toEqual({ tasks: ["base"], starts: ["P1", "P2", "P3", "random"], controlHz: 30 });
    expect(capabilitiesOf({ capabilities: {} })).toEqual({ tasks: [], starts: [], controlHz: null });
    expect(capabilitiesOf({ capabilities: { tasks: "base", starts: [1, "here"] } })).toEqual({ tasks: [], starts: ["here"], controlHz: null });
  });

  it("offers only policies of the robot's tasks, newest first, and P3 to start from", () => {
    const policies = [policy(1, "base"), policy(2, "full"), policy(5, "base")];
    expect(deployablePolicies(policies, { capabilities: TWIN }).map((p) => p.id)).toEqual([5, 1]);
    expect(deployablePolicies(policies, { capabilities: {} })).toEqual([]);
    expect(defaultStart(TWIN.starts)).toBe("P3");
    expect(defaultStart(["here"])).toBe("here");
  });
});

describe("deploying a policy that is not ready", () => {
  const weak = { id: 5, algo: "gail", task: "base", seed: 1, metrics: { overall: { framed_rate: 0.4 } }, ready: false, readiness: "frames 40% of evaluation shots, below 90%" };
  const good = { ...weak, id: 6, metrics: { overall: { framed_rate: 0.95 } }, ready: true, readiness: "" };

  it("marks it in the picker with the reason, a ready one with its framed rate only", () => {
    expect(deployOptionLabel(weak)).toBe("5 · gail · base · seed 1 · not ready: frames 40% of evaluation shots, below 90%");
    expect(deployOptionLabel(good)).toBe("6 · gail · base · seed 1 · framed 95%");
    expect(deployOptionLabel({ ...weak, metrics: {}, readiness: "not evaluated" })).toBe("5 · gail · base · seed 1 · not ready: not evaluated");
  });

  it("asks to confirm it first, saying why; a ready one deploys at once", () => {
    expect(deployConfirmation(weak)).toBe("Policy 5 is not ready: frames 40% of evaluation shots, below 90%. Deploy it anyway?");
    expect(deployConfirmation(good)).toBeNull();
  });
});

describe("the robot list", () => {
  it("says how long ago the robot was heard from", () => {
    const now = Date.parse("2026-12-12T10:00:00Z");
    expect(heardAgo(null, now)).toBe("never");
    expect(heardAgo("2026-12-12T09:59:57Z", now)).toBe("3 s ago");
    expect(heardAgo("2026-12-12T09:58:00Z", now)).toBe("2 min ago");
  });

  it("says why a robot cannot run", () => {
    const ready = { online: true, deploy_status: "ready", run_id: null, campaign_running: false, token_revoked: false };
    expect(whyCannotRun(ready)).toBeNull();
    expect(whyCannotRun({ ...ready, online: false })).toMatch(/offline/);
    expect(whyCannotRun({ ...ready, deploy_status: "pending" })).toMatch(/deploy/);
    expect(whyCannotRun({ ...ready, run_id: 4 })).toBe("run 4 is in progress");
  });
});

describe("withLiveStatus", () => {
  it("takes the deploy and the run from the robot's own live status only", () => {
    const robot = { id: 1, deployed_policy_id: null, deploy_status: "none", deploy_reason: "", run_id: null, online: true };
    const status = { robot_id: 1, deployed_policy_id: 3, deploy_status: "ready", deploy_reason: "", run: { id: 9 } };
    expect(withLiveStatus(robot, status)).toEqual({ ...robot, deployed_policy_id: 3, deploy_status: "ready", run_id: 9 });
    expect(withLiveStatus(robot, { ...status, robot_id: 2 })).toBe(robot);
    expect(withLiveStatus(robot, null)).toBe(robot);
  });
});
