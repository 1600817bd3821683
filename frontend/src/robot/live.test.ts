import { afterEach, beforeEach, describe, expect, it, vi } from "vitest";
import type { WebSocketLike } from "../teleop/socket";
import { type LiveConnection, LiveSocket, RENDER_PERIOD_MS, RobotLive } from "./live";
import { SAMPLE } from "./liveFixtures";
import { CLOSE_NOT_FOUND, REAL_FRAME, SIM_FRAME } from "./liveMessages";
import { connectionText } from "../components/LiveRunPanel";

/** A scriptable stand-in for the browser WebSocket: the test plays the server. */
class FakeSocket implements WebSocketLike {
  static all: FakeSocket[] = [];
  readyState = 1;
  binaryType: BinaryType = "blob";
  onopen: ((event: Event) => void) | null = null;
  onmessage: ((event: MessageEvent) => void) | null = null;
  onclose: ((event: CloseEvent) => void) | null = null;
  onerror: ((event: Event) => void) | null = null;
  closedWith: number | undefined;
  constructor(readonly url: string) {
    FakeSocket.all.push(this);
  }
  send() {}
  close(code?: number) {
    this.closedWith = code;
  }
  receive(data: unknown) {
    this.onmessage?.({ data } as MessageEvent);
  }
  serverClose(code: number, reason = "") {
    this.onclose?.({ code, reason } as CloseEvent);
  }
}

const last = () => FakeSocket.all[FakeSocket.all.length - 1]!;
const STATUS = JSON.stringify({ type: "status", robot_id: 1, online: true, deployed_policy_id: 3, deploy_status: "ready", deploy_reason: "", run: null });
const step = (n: number) => JSON.stringify({ type: "step", run_id: 7, step: n, real: SAMPLE, action: [0, 0], sim: SAMPLE, sim_ended: false, sim_outcome: null });

beforeEach(() => {
  FakeSocket.all = [];
  vi.useFakeTimers();
});
afterEach(() => vi.useRealTimers());

describe("LiveSocket", () => {
  it("is connected on the first status, reconnects after a drop, gives up on an unknown robot", () => {
    const states: LiveConnection[] = [];
    const socket = new LiveSocket({ url: "ws://studio/ws/robots/1/live", createSocket: (u) => new FakeSocket(u), onConnection: (s) => states.push(s), random: () => 0.5 });
    socket.start();
    expect(last().binaryType).toBe("arraybuffer");
    last().receive(STATUS);
    expect(socket.connection).toEqual({ kind: "connected" });
    last().serverClose(1006);
    expect(socket.connection).toMatchObject({ kind: "lost", retryInMs: 500, reason: "connection lost" });
    vi.advanceTimersByTime(500);
    expect(FakeSocket.all).toHaveLength(2);
    last().serverClose(CLOSE_NOT_FOUND, "no robot 1");
    expect(socket.connection).toEqual({ kind: "not_found", reason: "no robot 1" });
    vi.advanceTimersByTime(60_000);
    expect(FakeSocket.all).toHaveLength(2);
    expect(states.map((s) => s.kind)).toEqual(["connecting", "connected", "lost", "connecting", "not_found"]);
  });
});

describe("LiveSocket when the studio refuses the handshake", () => {
  it("says not signed in instead of retrying silently", async () => {
    const checkRefusal = vi.fn(async () => "not signed in");
    const socket = new LiveSocket({ url: "ws://studio/ws/robots/1/live", createSocket: (u) => new FakeSocket(u), random: () => 0.5, checkRefusal });
    socket.start();
    last().serverClose(1006); // closed before it opened: no status, no open event
    await vi.waitFor(() => expect(socket.connection).toEqual({ kind: "refused", reason: "not signed in" }));
    vi.advanceTimersByTime(60_000);
    expect(FakeSocket.all).toHaveLength(1);
    expect(connectionText(socket.connection)).toBe("no live feed: the studio refused it (not signed in)");
  });

  it("retries when the check does not explain it, and never asks once the feed spoke", async () => {
    const checkRefusal = vi.fn(async () => null);
    const socket = new LiveSocket({ url: "ws://x", createSocket: (u) => new FakeSocket(u), random: () => 0.5, checkRefusal });
    socket.start();
    last().serverClose(1006);
    await vi.waitFor(() => expect(socket.connection.kind).toBe("lost"));
    vi.advanceTimersByTime(500);
    last().receive(STATUS);
    last().serverClose(1006);
    expect(checkRefusal).toHaveBeenCalledTimes(1);
    socket.stop();
  });
});

describe("RobotLive", () => {
  it("folds messages into the view and series, and hands each camera its frames", () => {
    const live = new RobotLive(1, { url: "ws://studio/ws/robots/1/live", createSocket: (u) => new FakeSocket(u) });
    const real: Blob[] = [];
    const sim: Blob[] = [];
    live.onFrame("real", (b) => real.push(b));
    live.onFrame("sim", (b) => sim.push(b));
    live.start();
    last().receive(STATUS);
    last().receive(step(0));
    last().receive(new Uint8Array([REAL_FRAME, 0xff, 0xd8]).buffer);
    last().receive(new Uint8Array([SIM_FRAME, 0xff, 0xd8]).buffer);
    last().receive(new Uint8Array([SIM_FRAME, 0xff, 0xd8]).buffer);
    expect(live.getState().view).toMatchObject({ runId: 7, step: 0 });
    expect(live.series.real).toHaveLength(1);
    expect([real.length, sim.length]).toEqual([1, 2]);
    live.stop();
    expect(last().closedWith).toBe(1000);
  });

  it("re-renders for steps at most every RENDER_PERIOD_MS, but at once for the rest", () => {
    const live = new RobotLive(1, { url: "ws://x", createSocket: (u) => new FakeSocket(u) });
    const seen: (number | null)[] = [];
    live.subscribe((s) => seen.push(s.view.step));
    live.start();
    last().receive(STATUS);
    const before = seen.length;
    for (let n = 0; n < 5; n++) last().receive(step(n));
    expect(seen.length - before).toBeLessThanOrEqual(1);
    vi.advanceTimersByTime(RENDER_PERIOD_MS);
    expect(seen[seen.length - 1]).toBe(4);
    live.stop();
  });
});
