import { describe, expect, it } from "vitest";
import { CLOSE_NOT_FOUND, REAL_FRAME, SIM_FRAME, liveUrl, parseFrame, parseLiveMessage } from "./liveMessages";
import { SAMPLE } from "./liveFixtures";

describe("parseLiveMessage", () => {
  it("reads each of the feed's four messages, as the server sends them", () => {
    const status = {
      type: "status",
      robot_id: 1,
      online: true,
      deployed_policy_id: 3,
      deploy_status: "ready",
      deploy_reason: "",
      run: { id: 7, status: "running", start: "P3", seed: 12, policy_id: 3, campaign_id: null },
    };
    const step = { type: "step", run_id: 7, step: 41, real: SAMPLE, action: [0.8, -0.1], sim: { ...SAMPLE, x: 60 }, sim_ended: false, sim_outcome: null };
    const safety = { type: "safety", run_id: 7, event: "estop", detail: "e-stop from the studio", step: 42 };
    const finished = { type: "run_finished", run_id: 7, status: "stopped", outcome: "stopped", reason: "estop", steps: 42, total_reward: 3.5, sim_total_reward: null };
    for (const message of [status, step, safety, finished]) expect(parseLiveMessage(JSON.stringify(message))).toEqual(message);
    expect(parseLiveMessage(JSON.stringify({ ...status, run: null }))).toMatchObject({ run: null });
    expect(parseLiveMessage(JSON.stringify({ ...step, sim: null }))).toMatchObject({ sim: null });
  });

  it("ignores what is not JSON, unknown types and malformed messages", () => {
    expect(parseLiveMessage("not json")).toBeNull();
    expect(parseLiveMessage("[1, 2]")).toBeNull();
    expect(parseLiveMessage(JSON.stringify({ type: "hello" }))).toBeNull();
    expect(parseLiveMessage(JSON.stringify({ type: "toString" }))).toBeNull();
    // a step whose sample lacks a field, or carries a non-number
    expect(parseLiveMessage(JSON.stringify({ type: "step", run_id: 1, step: 0, real: { x: 1 }, action: [], sim: null, sim_ended: false, sim_outcome: null }))).toBeNull();
    expect(parseLiveMessage(JSON.stringify({ type: "safety", run_id: "7", event: "estop", detail: "", step: null }))).toBeNull();
    expect(parseLiveMessage(JSON.stringify({ type: "run_finished", run_id: 7 }))).toBeNull();
  });
});

describe("parseFrame", () => {
  const frame = (tag: number, ...jpeg: number[]) => new Uint8Array([tag, ...jpeg]).buffer;

  it("tells the robot's camera from the twin's and keeps the JPEG bytes", async () => {
    const real = parseFrame(frame(REAL_FRAME, 0xff, 0xd8, 0xff));
    expect(real?.camera).toBe("real");
    expect(real?.jpeg.type).toBe("image/jpeg");
    expect([...new Uint8Array(await real!.jpeg.arrayBuffer())]).toEqual([0xff, 0xd8, 0xff]);
    expect(parseFrame(frame(SIM_FRAME, 0xff, 0xd8))?.camera).toBe("sim");
  });

  it("drops an unknown tag and an empty frame", () => {
    expect(parseFrame(frame(0x03, 0xff))).toBeNull();
    expect(parseFrame(frame(REAL_FRAME))).toBeNull();
    expect(parseFrame(new ArrayBuffer(0))).toBeNull();
  });
});

describe("liveUrl", () => {
  it("is the robot's feed on the page's host, wss under https", () => {
    expect(liveUrl({ protocol: "http:", host: "127.0.0.1:8000" }, 4)).toBe("ws://127.0.0.1:8000/ws/robots/4/live");
    expect(liveUrl({ protocol: "https:", host: "studio.example" }, 4)).toBe("wss://studio.example/ws/robots/4/live");
    expect(CLOSE_NOT_FOUND).toBe(4404);
  });
});
