import { afterEach, beforeEach, describe, expect, it, vi } from "vitest";
import type { PadState } from "../teleop/gamepad";
import type { InputState } from "../teleop/protocol";
import type { WebSocketLike } from "../teleop/socket";
import { SAMPLE } from "./liveFixtures";
import type { Driver, LiveMessage } from "./liveMessages";
import { EMPTY_VIEW, applyLiveMessage, takeoverSummary } from "./liveView";
import { KEEPALIVE_MS, NOT_SENT, RobotTakeover, driverText, inputHeld, shouldSend, takeoverInput, takeoverUrl } from "./takeover";

const pad = (held: boolean, axes = [0, -1, 0, 0]): PadState => ({
  id: "pad",
  index: 0,
  mapping: "standard",
  axes,
  buttons: [0, 0, 0, 0, held ? 1 : 0, 0],
});

describe("who takes over, and what is sent", () => {
  it("holds with LB or RB on a pad or any drive key, as capture's dead-man", () => {
    expect(inputHeld(takeoverInput(pad(true), [0, 0, 0, 0]))).toBe(true);
    expect(inputHeld(takeoverInput(pad(false), [0, 0, 0, 0]))).toBe(false); // sticks alone do not drive
    expect(inputHeld(takeoverInput(null, [0, -1, 0, 0]))).toBe(true); // W
    expect(inputHeld(takeoverInput(pad(false), [1, 0, 0, 0]))).toBe(true); // keys override a pad
    expect(inputHeld({ axes: [0, -1], buttons: [0, 0, 0, 0, 1], source: "gamepad", connected: false, pad: "" })).toBe(false);
  });

  it("sends while held (changes and a keep-alive), one release, then nothing", () => {
    const held = takeoverInput(pad(true), [0, 0, 0, 0]);
    const released = takeoverInput(pad(false), [0, 0, 0, 0]);
    expect(shouldSend(NOT_SENT, released, 0)).toBe(false); // nobody touches the page: silence
    expect(shouldSend(NOT_SENT, held, 0)).toBe(true);
    const sent = { last: held, lastAt: 0, held: true };
    expect(shouldSend(sent, held, KEEPALIVE_MS - 1)).toBe(false);
    expect(shouldSend(sent, held, KEEPALIVE_MS)).toBe(true);
    expect(shouldSend(sent, takeoverInput(pad(true, [0, -0.5, 0, 0]), [0, 0, 0, 0]), 1)).toBe(true);
    expect(shouldSend(sent, released, 1)).toBe(true); // the hand-back
    expect(shouldSend({ last: released, lastAt: 1, held: false }, released, 500)).toBe(false);
  });

  it("says who drives: the policy, you, or another tab's operator", () => {
    expect(driverText("policy", true, true)).toBe("policy");
    expect(driverText("operator", true, true)).toBe("you");
    expect(driverText("operator", true, false)).toBe("an operator");
    expect(driverText("operator", false, true)).toBe("—");
    expect(driverText(null, true, false)).toBe("—");
    expect(takeoverUrl({ protocol: "https:", host: "studio:8000" }, 3)).toBe("wss://studio:8000/ws/robots/3/takeover");
  });
});

describe("the run's takeovers in the live view", () => {
  it("follows the driver step by step and keeps the run's log once it ended", () => {
    const step = (n: number, driver: Driver): LiveMessage => ({ type: "step", run_id: 7, step: n, real: SAMPLE, action: [0, 0], driver, sim: null, sim_ended: false, sim_outcome: null });
    let view = applyLiveMessage(EMPTY_VIEW, step(10, "policy"), 0);
    view = applyLiveMessage(view, { type: "takeover", run_id: 7, event: "start", step: 11, steps: 0, reason: "" }, 0);
    view = applyLiveMessage(view, step(11, "operator"), 0);
    expect(view.driver).toBe("operator");
    view = applyLiveMessage(view, { type: "takeover", run_id: 7, event: "end", step: 40, steps: 30, reason: "released" }, 0);
    expect(view.takeovers).toEqual([{ started_step: 11, ended_step: 40, steps: 30, reason: "released" }]);
    expect(view.events.map((e) => e.text)).toContain("handed back to the policy: steps 11–40 (30 steps, released)");
    const log = [{ started_step: 11, ended_step: 40, steps: 30, reason: "released" }];
    view = applyLiveMessage(
      view,
      { type: "run_finished", run_id: 7, status: "stopped", outcome: "stopped", reason: "estop", steps: 120, total_reward: 1, sim_total_reward: null, takeovers: log, operator_steps: 30 },
      0,
    );
    expect(view.driver).toBeNull();
    expect(takeoverSummary(view.takeovers, view.operatorSteps, view.step)).toBe("1 takeover: 30 of 120 steps (25%) driven by an operator");
    expect(takeoverSummary([], 0, 120)).toBe("no takeovers: the policy drove every step");
  });
});

class FakeSocket implements WebSocketLike {
  readyState = 0;
  binaryType: BinaryType = "blob";
  onopen: ((event: Event) => void) | null = null;
  onmessage: ((event: MessageEvent) => void) | null = null;
  onclose: ((event: CloseEvent) => void) | null = null;
  onerror: ((event: Event) => void) | null = null;
  readonly sent: InputState[] = [];
  closed = false;
  send(data: string): void {
    this.sent.push(JSON.parse(data));
  }
  close(): void {
    this.closed = true;
  }
  open(): void {
    this.readyState = 1;
    this.onopen?.(new Event("open"));
  }
}

describe("RobotTakeover", () => {
  beforeEach(() => {
    vi.useFakeTimers();
    vi.stubGlobal("window", new EventTarget());
    vi.stubGlobal("document", new EventTarget());
  });
  afterEach(() => {
    vi.useRealTimers();
    vi.unstubAllGlobals();
  });

  it("opens only while a run runs, sends the held pad, hands back on release, shows the studio's refusal", () => {
    const sockets: FakeSocket[] = [];
    let now = 0;
    let current: PadState | null = pad(false);
    const takeover = new RobotTakeover(1, {
      url: "ws://studio/ws/robots/1/takeover",
      createSocket: () => {
        const socket = new FakeSocket();
        sockets.push(socket);
        return socket;
      },
      readPad: () => current,
      now: () => now,
    });
    takeover.poll();
    expect(sockets).toHaveLength(0); // no run: no socket, nothing read
    takeover.setActive(true);
    const socket = sockets[0]!;
    socket.open();
    expect(takeover.getState().connection).toBe("open");
    takeover.poll();
    expect(socket.sent).toHaveLength(0);
    current = pad(true);
    takeover.poll();
    expect(socket.sent.map((m) => m.buttons[4])).toEqual([1]);
    expect(takeover.getState()).toMatchObject({ holding: true, drivingHere: true, source: "gamepad" });
    socket.onmessage?.(new MessageEvent("message", { data: JSON.stringify({ type: "error", message: "another operator is driving robot 1", about: "takeover" }) }));
    expect(takeover.getState().problem).toBe("another operator is driving robot 1");
    now = 10;
    current = pad(false);
    takeover.poll();
    expect(socket.sent.map((m) => m.buttons[4])).toEqual([1, 0]); // the release, once
    expect(takeover.getState()).toMatchObject({ holding: false, drivingHere: true }); // the robot's steps catch up
    now = 2000;
    takeover.poll();
    expect(socket.sent).toHaveLength(2);
    expect(takeover.getState().drivingHere).toBe(false);
    takeover.setActive(false);
    expect(socket.closed).toBe(true);
    expect(takeover.getState().connection).toBe("off");
  });
  it("drives with capture's keys: W held takes over at once, its release hands back, and nothing is heard once the run ends", () => {
    const socket = new FakeSocket();
    const takeover = new RobotTakeover(1, { url: "ws://studio/ws/robots/1/takeover", createSocket: () => socket, readPad: () => null, now: () => 0 });
    takeover.setActive(true);
    socket.open();
    const key = (type: string, code: string) => window.dispatchEvent(Object.assign(new Event(type, { cancelable: true }), { code, key: "" }));
    key("keydown", "KeyW");
    expect(socket.sent.map((m) => [m.source, ...m.axes])).toEqual([["keyboard", 0, -1, 0, 0]]); // within the key's event
    expect(takeover.getState()).toMatchObject({ holding: true, source: "keyboard" });
    key("keyup", "KeyW");
    expect(socket.sent.map((m) => m.axes)).toEqual([[0, -1, 0, 0], [0, 0, 0, 0]]); // the hand-back
    takeover.setActive(false);
    key("keydown", "KeyW");
    expect(socket.sent).toHaveLength(2);
  });
});
