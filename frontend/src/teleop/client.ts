// The studio's teleop session as the UI sees it: one socket for the whole app (so
// switching pages mid-take does not drop the take), the 60 Hz input loop that turns
// the pad or keyboard into `input` messages, and the latest state for the pages.
import { type PadState, readGamepad } from "./gamepad";
import { INITIAL_TRACKING, type PadTracking, decideInput, sameInput, trackPad } from "./controller";
import { HeldDriveKeys } from "./keyboard";
import {
  type ClientMessage,
  type ErrorMessage,
  type Hello,
  type InputState,
  type RecordingTelemetry,
  type ServerMessage,
  type Start,
  type Telemetry,
  encodeInput,
  encodeRollout,
} from "./protocol";
import { type ConnectionState, TeleopSocket, teleopUrl } from "./socket";
import { auth } from "../auth/session";

/** Up to 60 input messages a second (the protocol's ceiling). */
export const INPUT_PERIOD_MS = 1000 / 60;
/** Resend an unchanged input this often: the server stops the robot on input older than 250 ms. */
export const KEEPALIVE_MS = 50;
export const PING_PERIOD_MS = 2000;
/** How much framing history the live plot keeps. */
export const HISTORY_MS = 10_000;

export interface FramingSample {
  /** performance.now() when it arrived: monotonic, unlike time_s which restarts on reset. */
  at: number;
  x: number;
  y: number;
  area: number;
  visible: boolean;
}

export interface TeleopState {
  connection: ConnectionState;
  hello: Hello | null;
  telemetry: Telemetry | null;
  pad: PadState | null;
  padLost: boolean;
  /** What the input loop sends now. */
  input: InputState | null;
  keysHeld: boolean;
  rttMs: number | null;
  /** Outcome of the last save/discard ("Saved demo 12"), until the next action. */
  saveStatus: string | null;
  /** The last `error` reply, until the next action. */
  error: string | null;
  /** A save or discard is awaiting its reply. */
  pending: "save" | "discard" | null;
  /** The connection dropped during a take (the server kept it as an incomplete demo). */
  interrupted: string | null;
  /** The take cannot be written to storage (from telemetry): shown until a retry succeeds. */
  storageProblem: string | null;
}

export const INTERRUPTED_TEXT =
  "The connection dropped during a take: the server kept it as an incomplete demo. Keep or discard it in the Library (status: incomplete).";

/**
 * The banner while the server cannot write the take (docs/protocol.md, "Recording
 * states"), or null. Read from every telemetry message, so it shows as soon as the
 * take pauses for storage and goes the moment a retried flush succeeds.
 */
export function storageProblemText(recording: RecordingTelemetry | null | undefined): string | null {
  if (!recording) return null;
  const reason = recording.storage_error || "the data folder cannot be written";
  if (recording.state === "paused" && recording.paused_reason === "storage") {
    return `The take is paused: saving it failed (${reason}). Nothing recorded is lost; it resumes when the data folder can be written again.`;
  }
  if (recording.state === "stopped" && recording.storage_error) {
    return `The take is stopped but not written yet: saving it failed (${reason}). Nothing recorded is lost; save it once the data folder can be written again.`;
  }
  return null;
}

/** What the notice under the take's buttons says for an `error`, or null when a banner says it. */
export function errorNoticeText(message: ErrorMessage): string | null {
  switch (message.about) {
    case "connect": // the busy banner
    case "flush": // the storage banner, from telemetry (it also knows when the take resumes)
      return null;
    case "save":
      return `Save failed: ${message.message.replace(/^save failed:\s*/i, "")}`;
    case "rollout": // an unknown policy, one without an ONNX file, or a take already running
      return `Could not run the policy: ${message.message}`;
    default:
      return message.message;
  }
}
/** Input display refreshes at most this often (a moving stick changes every poll). */
const DISPLAY_PERIOD_MS = 33;

type Listener = (state: TeleopState) => void;
type FrameListener = (frame: Blob) => void;

export class TeleopClient {
  private state: TeleopState = {
    connection: { kind: "connecting", attempt: 0, retrying: null },
    hello: null,
    telemetry: null,
    pad: null,
    padLost: false,
    input: null,
    keysHeld: false,
    rttMs: null,
    saveStatus: null,
    error: null,
    pending: null,
    interrupted: null,
    storageProblem: null,
  };
  private lastDisplayAt = 0;
  private readonly listeners = new Set<Listener>();
  private readonly frameListeners = new Set<FrameListener>();
  private readonly socket: TeleopSocket;
  /** Keys drive only while the Capture page is shown (setKeyboardActive). */
  private readonly keys = new HeldDriveKeys({ onChange: () => this.poll(), accepts: () => this.keyboardActive });
  private tracking: PadTracking = INITIAL_TRACKING;
  private lastSent: InputState | null = null;
  private lastSentAt = 0;
  private keyboardActive = false;
  private started = false;
  private timers: ReturnType<typeof setInterval>[] = [];
  /** The live plot reads this directly (every frame), not through re-renders. */
  readonly history: FramingSample[] = [];

  constructor() {
    this.socket = new TeleopSocket({
      url: () => teleopUrl(location),
      onStatus: (connection) => {
        this.lastSent = null; // a new socket needs the current input at once
        const take = this.state.telemetry?.recording.state;
        const lostTake = this.state.connection.kind === "connected" && connection.kind !== "connected" && take !== undefined && take !== "idle";
        this.update({
          connection,
          ...(connection.kind === "connected" ? {} : { pending: null }),
          ...(lostTake ? { interrupted: INTERRUPTED_TEXT } : {}),
        });
      },
      onMessage: (message) => this.receive(message),
      onFrame: (frame) => this.frameListeners.forEach((listener) => listener(frame)),
      // Driving needs the operator role (app/security/guard.py): a viewer is told so.
      checkRefusal: () => auth.socketRefusal("operator"),
    });
  }

  getState(): TeleopState {
    return this.state;
  }

  subscribe(listener: Listener): () => void {
    this.listeners.add(listener);
    return () => this.listeners.delete(listener);
  }

  onFrame(listener: FrameListener): () => void {
    this.frameListeners.add(listener);
    return () => this.frameListeners.delete(listener);
  }

  /** Connect (on the first visit to Capture) and start the input loop; idempotent, but a
   * connection the studio refused (not signed in then) is tried again. */
  start(): void {
    if (this.started) {
      if (this.state.connection.kind === "refused") this.socket.retryNow();
      return;
    }
    this.started = true;
    this.socket.start();
    this.timers.push(setInterval(() => this.poll(), INPUT_PERIOD_MS));
    this.timers.push(setInterval(() => this.socket.send({ type: "ping", t: performance.now() }), PING_PERIOD_MS));
    this.keys.attach();
  }

  retryNow(): void {
    this.socket.retryNow();
  }

  /** Close the socket and stop the input loop (on signing out); start() begins again. */
  stop(): void {
    if (!this.started) return;
    this.started = false;
    this.timers.forEach((timer) => clearInterval(timer));
    this.timers = [];
    this.keys.detach();
    this.socket.stop();
    this.lastSent = null;
    this.update({ connection: { kind: "connecting", attempt: 0, retrying: null }, hello: null, telemetry: null, pending: null });
  }

  /** Keys drive the robot only while the Capture page is shown. */
  setKeyboardActive(active: boolean): void {
    this.keyboardActive = active;
    if (!active) this.keys.release();
  }

  send(message: ClientMessage): boolean {
    return this.socket.send(message);
  }

  /** Send a command the operator asked for, clearing the last notices first. */
  command(message: ClientMessage): boolean {
    const pending = message.type === "save" || message.type === "discard" ? message.type : null;
    const sent = this.socket.send(message);
    this.update({
      saveStatus: null,
      interrupted: null,
      error: sent ? null : "Not connected: the command was not sent.",
      pending: sent ? pending : null,
    });
    return sent;
  }

  /**
   * Run a registered policy from `start` as a take (docs/protocol.md, `rollout`): the
   * policy drives, the operator takes over by holding the dead-man. False when it was not
   * sent (no policy chosen, or not connected: the notice says why).
   */
  rollout(policyId: number | null, start: Start, operator: string): boolean {
    const message = encodeRollout(policyId, start, operator);
    if (!message.ok) {
      this.showError(message.error);
      return false;
    }
    return this.command(message.value);
  }

  showError(error: string): void {
    this.update({ error, saveStatus: null });
  }

  private update(patch: Partial<TeleopState>): void {
    this.state = { ...this.state, ...patch };
    this.listeners.forEach((listener) => listener(this.state));
  }

  private receive(message: ServerMessage): void {
    switch (message.type) {
      case "hello":
        this.update({ hello: message, telemetry: null, storageProblem: null });
        break;
      case "telemetry": {
        const now = performance.now();
        // A new take starts at its start position: the plot shows that take alone, not the
        // end of the last one (nor the wait before it). A take resuming from a pause goes on.
        const before = this.state.telemetry?.recording.state;
        if (message.recording.state === "recording" && before !== "recording" && before !== "paused") this.history.length = 0;
        const { x, y, area, visible } = message.framing;
        this.history.push({ at: now, x, y, area, visible });
        while (this.history.length > 0 && (this.history[0]?.at ?? now) < now - HISTORY_MS) this.history.shift();
        this.update({ telemetry: message, storageProblem: storageProblemText(message.recording) });
        break;
      }
      case "saved":
        this.update({ saveStatus: `Saved demo ${message.demo_id}`, error: null, pending: null });
        break;
      case "discarded":
        this.update({ saveStatus: "Take discarded", error: null, pending: null });
        break;
      case "error": {
        const text = errorNoticeText(message);
        if (text !== null) this.update({ error: text, pending: null });
        break;
      }
      case "pong":
        this.update({ rttMs: Math.max(0, performance.now() - message.t) });
        break;
    }
  }

  private poll(): void {
    const pad = readGamepad();
    const recording = this.state.telemetry?.recording.state;
    this.tracking = trackPad(this.tracking, pad, recording);
    const keyAxes = this.keys.axes();
    const input = decideInput(pad, keyAxes, this.tracking);
    const now = performance.now();
    if (this.socket.connected && (!sameInput(this.lastSent, input) || now - this.lastSentAt >= KEEPALIVE_MS)) {
      if (this.socket.send(encodeInput(input, now))) {
        this.lastSent = input;
        this.lastSentAt = now;
      }
    }
    // Re-render only when something shown changed, and a moving stick at most ~30
    // times a second; connecting, losing or switching a pad shows at once.
    const keysHeld = this.keys.anyHeld;
    const prev = this.state;
    const urgent = prev.padLost !== this.tracking.lost || prev.keysHeld !== keysHeld || prev.pad?.id !== pad?.id;
    const changed = urgent || !sameInput(prev.input, input) || (pad !== null && prev.pad !== null && !sameInput(asInput(prev.pad), asInput(pad)));
    if (urgent || (changed && now - this.lastDisplayAt >= DISPLAY_PERIOD_MS)) {
      this.lastDisplayAt = now;
      this.update({ pad, padLost: this.tracking.lost, input, keysHeld });
    }
  }
}

function asInput(pad: PadState): InputState {
  return { axes: pad.axes, buttons: pad.buttons, source: "gamepad", connected: true, pad: pad.id };
}

/** The app's one teleop client. */
export const teleop = new TeleopClient();
