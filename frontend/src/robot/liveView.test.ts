import { describe, expect, it } from "vitest";
import type { LiveMessage, LiveStatus } from "./liveMessages";
import { SAMPLE } from "./liveFixtures";
import { EMPTY_VIEW, MAX_EVENTS, type LiveView, applyLiveMessage } from "./liveView";

const status = (patch: Partial<LiveStatus> = {}): LiveStatus => ({
  type: "status",
  robot_id: 1,
  online: true,
  deployed_policy_id: 3,
  deploy_status: "ready",
  deploy_reason: "",
  run: null,
  ...patch,
});
const run = { id: 7, status: "running", start: "P3", seed: 12, policy_id: 3, campaign_id: null };
const step = (n: number, runId = 7): LiveMessage => ({ type: "step", run_id: runId, step: n, real: SAMPLE, action: [0, 0], sim: SAMPLE, sim_ended: false, sim_outcome: null });
const fold = (messages: LiveMessage[], view: LiveView = EMPTY_VIEW) => messages.reduce((v, m) => applyLiveMessage(v, m, 1000), view);

describe("applyLiveMessage", () => {
  it("follows a run from its status through its steps to its end", () => {
    const view = fold([
      status(),
      status({ run }),
      step(0),
      step(1),
      { type: "safety", run_id: 7, event: "estop", detail: "e-stop from the studio", step: 2 },
      { type: "run_finished", run_id: 7, status: "stopped", outcome: "stopped", reason: "estop", steps: 3, total_reward: 1.5, sim_total_reward: 2 },
      status({ run: null }),
    ]);
    expect(view).toMatchObject({ runId: 7, runStatus: "stopped", start: "P3", step: 3, outcome: "stopped", reason: "estop", lastFinishedRunId: 7 });
    expect(view.events.map((e) => e.kind)).toEqual(["run", "safety", "finished"]);
    expect(view.events[0]?.text).toBe("run 7 of policy 3 from P3, seed 12");
    expect(view.events[1]?.text).toBe("safety estop at step 2: e-stop from the studio");
    expect(view.events[2]?.text).toBe("run 7 stopped: stopped (estop), 3 steps, reward 1.5 real / 2.0 sim");
  });

  it("starts over for a new run and notes deploys and the robot going offline", () => {
    const first = fold([status({ deploy_status: "pending" }), step(5)]);
    expect(first).toMatchObject({ runId: 7, step: 5, runStatus: "running" });
    const next = fold(
      [
        status({ deploy_status: "refused", deploy_reason: "the contract's task is full" }),
        status({ deploy_status: "refused", deploy_reason: "the contract's task is full", online: false }),
        step(0, 8),
      ],
      first,
    );
    expect(next).toMatchObject({ runId: 8, step: 0, outcome: null });
    expect(next.events.map((e) => e.text)).toEqual(["deploy: policy 3 refused: the contract's task is full", "robot offline"]);
  });

  it("says when the twin's episode ends, once", () => {
    const ended: LiveMessage = { type: "step", run_id: 7, step: 90, real: SAMPLE, action: [], sim: SAMPLE, sim_ended: true, sim_outcome: "success" };
    const view = fold([step(89), ended, { ...ended, step: 91 }]);
    expect(view.simOutcome).toBe("success");
    expect(view.events.map((e) => e.text)).toEqual(["sim twin ended: success (step 90)"]);
  });

  it("keeps only the newest events", () => {
    const safety: LiveMessage = { type: "safety", run_id: 7, event: "clamped", detail: "", step: null };
    const view = fold(Array.from({ length: MAX_EVENTS + 5 }, () => safety));
    expect(view.events).toHaveLength(MAX_EVENTS);
    expect(view.events[0]?.id).toBe(6);
  });
});
