import { afterEach, beforeEach, describe, expect, it, vi } from "vitest";
import { BUSY_TEXT, UNREACHABLE_TEXT, connectionText, refusedText } from "./connectionText";
import type { ServerMessage } from "./protocol";
import {
  BACKOFF_MAX_MS,
  BUSY_RETRY_MS,
  describeClose,
  type ConnectionState,
  TeleopSocket,
  type WebSocketLike,
  backoffDelay,
  teleopUrl,
} from "./socket";

/** A scriptable stand-in for the browser WebSocket. */
class FakeSocket implements WebSocketLike {
  static all: FakeSocket[] = [];
  readyState = 0;
  binaryType: BinaryType = "blob";
  onopen: ((event: Event) => void) | null = null;
  onmessage: ((event: MessageEvent) => void) | null = null;
  onclose: ((event: CloseEvent) => void) | null = null;
  onerror: ((event: Event) => void) | null = null;
  sent: string[] = [];
  closedWith: number | undefined;

  constructor(readonly url: string) {
    FakeSocket.all.push(this);
  }
  send(data: string) {
    this.sent.push(data);
  }
  close(code?: number) {
    this.closedWith = code;
    this.readyState = 3;
  }
  // -- the server's side
  open() {
    this.readyState = 1;
    this.onopen?.({} as Event);
  }
  receive(data: string | Blob) {
    this.onmessage?.({ data } as MessageEvent);
  }
  hello() {
    this.receive(JSON.stringify({ type: "hello", protocol: 1, task: "base", start: "P3", frame_width: 320, frame_height: 240, control_hz: 30, mapping: {} }));
  }
  serverClose(code: number, reason = "") {
    this.readyState = 3;
    this.onclose?.({ code, reason } as CloseEvent);
  }
}

function setup(watchdogMs = 3000) {
  const states: ConnectionState[] = [];
  const messages: ServerMessage[] = [];
  const frames: Blob[] = [];
  const socket = new TeleopSocket({
    url: "ws://studio/ws/teleop",
    createSocket: (url) => new FakeSocket(url),
    onStatus: (s) => states.push(s),
    onMessage: (m) => messages.push(m),
    onFrame: (f) => frames.push(f),
    random: () => 0.5, // no jitter
    watchdogMs,
  });
  return { socket, states, messages, frames, last: () => FakeSocket.all[FakeSocket.all.length - 1]! };
}

beforeEach(() => {
  FakeSocket.all = [];
  vi.useFakeTimers();
});
afterEach(() => {
  vi.useRealTimers();
});

describe("teleopUrl", () => {
  it("follows the page's scheme and host", () => {
    expect(teleopUrl({ protocol: "http:", host: "localhost:8000" })).toBe("ws://localhost:8000/ws/teleop");
    expect(teleopUrl({ protocol: "https:", host: "studio.example" })).toBe("wss://studio.example/ws/teleop");
  });
});

describe("backoffDelay", () => {
  it("doubles from 0.5 s up to 10 s", () => {
    const mid = () => 0.5;
    expect([0, 1, 2, 3, 4, 5, 9].map((a) => backoffDelay(a, mid))).toEqual([500, 1000, 2000, 4000, 8000, 10000, 10000]);
  });

  it("jitters by ±20%", () => {
    expect(backoffDelay(0, () => 0)).toBe(400);
    expect(backoffDelay(10, () => 0.999999)).toBeLessThanOrEqual(BACKOFF_MAX_MS * 1.2);
  });
});

describe("TeleopSocket", () => {
  it("is connected only after hello, and delivers messages and frames", () => {
    const { socket, states, messages, frames, last } = setup();
    socket.start();
    expect(states.at(-1)).toEqual({ kind: "connecting", attempt: 0, retrying: null });
    last().open();
    expect(socket.connected).toBe(false);
    last().hello();
    expect(states.at(-1)).toEqual({ kind: "connected" });
    expect(socket.connected).toBe(true);
    last().receive('{"type":"saved","demo_id":3,"steps":10}');
    last().receive("garbage");
    last().receive(new Blob([new Uint8Array([0xff, 0xd8])]));
    expect(messages.map((m) => m.type)).toEqual(["hello", "saved"]);
    expect(frames).toHaveLength(1);
    expect(frames[0]?.type).toBe("image/jpeg");
    socket.stop();
  });

  it("sends JSON when connected, nothing otherwise, and never a frame over 16 KiB", () => {
    const { socket, last } = setup();
    expect(socket.send({ type: "stop" })).toBe(false);
    socket.start();
    expect(socket.send({ type: "stop" })).toBe(false); // still connecting
    last().open();
    last().hello();
    expect(socket.send({ type: "stop" })).toBe(true);
    expect(last().sent).toEqual(['{"type":"stop"}']);
    expect(socket.send({ type: "save", tags: [], notes: "x".repeat(17_000), rating: null })).toBe(false);
    expect(last().sent).toHaveLength(1);
    socket.stop();
  });

  it("reconnects with growing delays when the server is unreachable, and resets after hello", () => {
    const { socket, states, last } = setup();
    socket.start();
    last().serverClose(1006);
    expect(states.at(-1)).toMatchObject({ kind: "unreachable", retryInMs: 500 });
    expect(connectionText(states.at(-1)!)).toBe(UNREACHABLE_TEXT);
    vi.advanceTimersByTime(499);
    expect(FakeSocket.all).toHaveLength(1);
    vi.advanceTimersByTime(1);
    expect(FakeSocket.all).toHaveLength(2);
    // while retrying, the banner keeps saying what is wrong
    expect(connectionText(states.at(-1)!)).toBe(UNREACHABLE_TEXT);
    last().serverClose(1006);
    expect(states.at(-1)).toMatchObject({ kind: "unreachable", retryInMs: 1000 });
    vi.advanceTimersByTime(1000);
    last().open();
    last().hello();
    expect(connectionText(states.at(-1)!)).toBe("connected");
    last().serverClose(1006);
    expect(states.at(-1)).toMatchObject({ kind: "unreachable", retryInMs: 500 });
    socket.stop();
  });

  it("says the studio is busy on 4409 and keeps polling for the robot", () => {
    const { socket, states, messages, last } = setup();
    socket.start();
    last().open();
    last().receive('{"type":"error","message":"studio busy: another tab is driving the robot","about":"connect"}');
    last().serverClose(4409, "studio busy");
    expect(states.at(-1)).toEqual({ kind: "busy", retryInMs: BUSY_RETRY_MS });
    expect(connectionText(states.at(-1)!)).toBe(BUSY_TEXT);
    expect(messages.at(-1)?.type).toBe("error");
    vi.advanceTimersByTime(BUSY_RETRY_MS);
    expect(FakeSocket.all).toHaveLength(2);
    expect(connectionText(states.at(-1)!)).toBe(BUSY_TEXT);
    last().open();
    last().hello();
    expect(states.at(-1)).toEqual({ kind: "connected" });
    socket.stop();
  });

  it("drops a connection that went silent (no telemetry) and reconnects", () => {
    const { socket, states, last } = setup(1000);
    socket.start();
    last().open();
    last().hello();
    const first = last();
    vi.advanceTimersByTime(1400);
    expect(states.at(-1)).toMatchObject({ kind: "unreachable" });
    expect(first.closedWith).toBe(4000);
    vi.advanceTimersByTime(500);
    expect(FakeSocket.all).toHaveLength(2);
    socket.stop();
  });

  it("stops reconnecting after stop()", () => {
    const { socket, last } = setup();
    socket.start();
    last().open();
    last().hello();
    socket.stop();
    expect(last().closedWith).toBe(1000);
    vi.advanceTimersByTime(60_000);
    expect(FakeSocket.all).toHaveLength(1);
  });

  it("reconnects at once on retryNow()", () => {
    const { socket, last } = setup();
    socket.start();
    last().serverClose(1006);
    socket.retryNow();
    expect(FakeSocket.all).toHaveLength(2);
    socket.stop();
  });
});

describe("TeleopSocket when the studio refuses the handshake", () => {
  /** As `setup`, with a refusal check the test answers. */
  function refusing(answer: () => Promise<string | null>) {
    const states: ConnectionState[] = [];
    const checks = vi.fn(answer);
    const socket = new TeleopSocket({
      url: "ws://studio/ws/teleop",
      createSocket: (url) => new FakeSocket(url),
      onStatus: (s) => states.push(s),
      random: () => 0.5,
      checkRefusal: checks,
    });
    return { socket, states, checks, last: () => FakeSocket.all[FakeSocket.all.length - 1]! };
  }

  it("says why and stops retrying when the check explains it (not signed in)", async () => {
    const { socket, states, checks, last } = refusing(async () => "not signed in");
    socket.start();
    last().serverClose(1006); // a refused handshake: no open event, then close 1006
    await vi.waitFor(() => expect(socket.status).toEqual({ kind: "refused", reason: "not signed in" }));
    expect(checks).toHaveBeenCalledTimes(1);
    vi.advanceTimersByTime(60_000);
    expect(FakeSocket.all).toHaveLength(1); // no loop of silent retries
    expect(connectionText(states[states.length - 1]!)).toBe(refusedText("not signed in"));
    expect(refusedText("not signed in")).toContain("not signed in");
    // Signed in again: retryNow connects.
    socket.retryNow();
    expect(FakeSocket.all).toHaveLength(2);
    socket.stop();
  });

  it("retries as for a lost connection when the check cannot explain it", async () => {
    const { socket, last } = refusing(async () => null);
    socket.start();
    last().serverClose(1006);
    await vi.waitFor(() => expect(socket.status.kind).toBe("unreachable"));
    vi.advanceTimersByTime(500);
    expect(FakeSocket.all).toHaveLength(2);
    socket.stop();
  });

  it("does not ask when the socket had opened (a dropped connection is no refusal)", () => {
    const { socket, checks, last } = refusing(async () => "not signed in");
    socket.start();
    last().open();
    last().hello();
    last().serverClose(1006);
    expect(checks).not.toHaveBeenCalled();
    expect(socket.status.kind).toBe("unreachable");
    socket.stop();
  });

  it("ignores an answer that comes after stop()", async () => {
    let answer: (value: string | null) => void = () => undefined;
    const { socket, states, last } = refusing(() => new Promise((resolve) => (answer = resolve)));
    socket.start();
    last().serverClose(1006);
    socket.stop();
    answer("not signed in");
    await Promise.resolve();
    expect(states.some((s) => s.kind === "refused")).toBe(false);
  });
});

describe("describeClose", () => {
  it("explains the close codes", () => {
    expect(describeClose(1009, "message over 16384 bytes")).toBe("message over 16384 bytes");
    expect(describeClose(1006, "")).toBe("connection lost");
    expect(describeClose(1012, "")).toBe("the server stopped or is restarting");
    expect(describeClose(4000, "no telemetry from the server")).toBe("no telemetry from the server");
  });
});

describe("connectionText", () => {
  it("words each state", () => {
    expect(connectionText({ kind: "connecting", attempt: 0, retrying: null })).toBe("connecting…");
    expect(connectionText({ kind: "connected" })).toBe("connected");
    expect(connectionText({ kind: "unreachable", retryInMs: 1, reason: "x" })).toBe("Server unreachable — retrying…");
    expect(connectionText({ kind: "busy", retryInMs: 1 })).toBe("Studio busy: another tab is driving the robot");
    expect(connectionText({ kind: "refused", reason: "not signed in" })).toBe("The studio refused the connection: not signed in");
  });
});
