// Taking over a running robot from the Robot page (docs/robot.md, "Taking over a running
// robot"): while a run is running, holding the dead-man on the pad (LB or RB) or a keyboard
// drive key sends the controller to `/ws/robots/{id}/takeover` as the teleop socket's
// `input` messages; the studio maps them as capture does and the robot drives with them
// from its next step; releasing (or 250 ms without input) hands back to the policy.
// The pad, keyboard and message code is capture's (../teleop), not a copy of it.
import { auth } from "../auth/session";
import { INITIAL_TRACKING, decideInput, sameInput } from "../teleop/controller";
import { deadmanHeld, readGamepad, type PadState } from "../teleop/gamepad";
import { HeldDriveKeys } from "../teleop/keyboard";
import { type InputState, encodeInput } from "../teleop/protocol";
import { type WebSocketLike, backoffDelay, describeClose } from "../teleop/socket";
import type { Driver } from "./liveMessages";

/** The pad is read as often as capture reads it (the protocol's ceiling, 60 a second). */
export const POLL_MS = 1000 / 60;
/** A held, unchanged input is resent this often: the robot hands back after 250 ms without. */
export const KEEPALIVE_MS = 50;
/** After a release, the page keeps saying "you" while the robot's steps catch up. */
export const HANDBACK_GRACE_MS = 1000;

/** Whether an input takes over: the studio's rule (app/robots/takeover.py `input_held`),
 * capture's dead-man: LB or RB on a connected pad, or any keyboard drive key held. */
export function inputHeld(input: InputState): boolean {
  if (!input.connected) return false;
  return input.source === "keyboard" ? input.axes.some((a) => a !== 0) : deadmanHeld(input.buttons);
}

/** The input of one poll: the pad, or the keyboard's keys when any is held (as in capture). */
export function takeoverInput(pad: PadState | null, keyAxes: readonly number[]): InputState {
  return decideInput(pad, keyAxes, INITIAL_TRACKING);
}

export interface SendState {
  /** The last input sent, and when (performance.now()). */
  last: InputState | null;
  lastAt: number;
  /** The last input sent was held: a release is owed when it lets go. */
  held: boolean;
}

export const NOT_SENT: SendState = { last: null, lastAt: 0, held: false };

/**
 * Whether to send `input` now: while held, on any change and every KEEPALIVE_MS; on
 * letting go, once (the hand-back, at once rather than 250 ms later); otherwise nothing,
 * so a page nobody touches sends nothing.
 */
export function shouldSend(prev: SendState, input: InputState, now: number): boolean {
  const held = inputHeld(input);
  if (!held) return prev.held;
  return !prev.held || !sameInput(prev.last, input) || now - prev.lastAt >= KEEPALIVE_MS;
}

/** Who the Run panel says is driving: "policy", "you" (this page's input), or "an operator"
 * (another tab's); a dash when no run is running. */
export function driverText(driver: Driver | null, running: boolean, drivingHere: boolean): string {
  if (!running || driver === null) return "—";
  if (driver === "policy") return "policy";
  return drivingHere ? "you" : "an operator";
}

/** ws:// or wss:// to the robot's takeover socket on the page's own host. */
export function takeoverUrl(loc: { protocol: string; host: string }, robotId: number): string {
  const scheme = loc.protocol === "https:" ? "wss:" : "ws:";
  return `${scheme}//${loc.host}/ws/robots/${robotId}/takeover`;
}

export type TakeoverConnection = "off" | "connecting" | "open" | "lost" | "refused";

export interface TakeoverState {
  /** off while no run is running (no socket then). */
  connection: TakeoverConnection;
  /** The dead-man (or a drive key) is held now. */
  holding: boolean;
  /** This page is holding, or let go under HANDBACK_GRACE_MS ago. */
  drivingHere: boolean;
  source: InputState["source"] | null;
  /** The studio's last refusal ("another operator is driving robot 1"), or why the socket is refused or lost. */
  problem: string | null;
}

export const IDLE_TAKEOVER: TakeoverState = { connection: "off", holding: false, drivingHere: false, source: null, problem: null };

export interface RobotTakeoverOptions {
  url?: string;
  createSocket?: (url: string) => WebSocketLike;
  readPad?: () => PadState | null;
  now?: () => number;
  /** Why a handshake that closed before it opened was refused (the operator role is needed), or null. */
  checkRefusal?: () => Promise<string | null>;
  random?: () => number;
}

const OPEN = 1;
type Listener = (state: TakeoverState) => void;

/** One robot's takeover: the socket while a run is running, the 60 Hz poll, the keys held. */
export class RobotTakeover {
  private state: TakeoverState = IDLE_TAKEOVER;
  private readonly listeners = new Set<Listener>();
  private socket: WebSocketLike | null = null;
  private active = false;
  private attempt = 0;
  private retryTimer: ReturnType<typeof setTimeout> | null = null;
  private pollTimer: ReturnType<typeof setInterval> | null = null;
  private sent: SendState = NOT_SENT;
  private releasedAt = -Infinity;
  private readonly keys = new HeldDriveKeys({ onChange: () => this.poll() });
  private readonly now: () => number;

  constructor(
    readonly robotId: number,
    private readonly options: RobotTakeoverOptions = {},
  ) {
    this.now = options.now ?? (() => performance.now());
  }

  getState(): TakeoverState {
    return this.state;
  }

  subscribe(listener: Listener): () => void {
    this.listeners.add(listener);
    return () => this.listeners.delete(listener);
  }

  /** A run is running (connect, poll, listen to the keys) or not (close everything). */
  setActive(active: boolean): void {
    if (active === this.active) return;
    this.active = active;
    if (active) {
      this.attempt = 0;
      this.connect();
      this.pollTimer = setInterval(() => this.poll(), POLL_MS);
      this.keys.attach();
      return;
    }
    if (this.pollTimer !== null) clearInterval(this.pollTimer);
    if (this.retryTimer !== null) clearTimeout(this.retryTimer);
    this.pollTimer = this.retryTimer = null;
    this.keys.detach();
    this.closeSocket();
    this.sent = NOT_SENT;
    this.releasedAt = -Infinity;
    this.update(IDLE_TAKEOVER);
  }

  stop(): void {
    this.setActive(false);
  }

  /** One poll: read the pad and keys, send when due, say what changed. */
  poll(): void {
    if (!this.active) return;
    const now = this.now();
    const input = takeoverInput((this.options.readPad ?? readGamepad)(), this.keys.axes());
    const holding = inputHeld(input);
    const socket = this.socket;
    if (socket && socket.readyState === OPEN && shouldSend(this.sent, input, now)) {
      socket.send(JSON.stringify(encodeInput(input, now)));
      this.sent = { last: input, lastAt: now, held: holding };
    }
    if (this.state.holding && !holding) this.releasedAt = now;
    const drivingHere = holding || now - this.releasedAt < HANDBACK_GRACE_MS;
    const startsHolding = holding && !this.state.holding;
    if (holding !== this.state.holding || drivingHere !== this.state.drivingHere || (holding && input.source !== this.state.source)) {
      // A new hold starts afresh: the last refusal may no longer hold.
      this.update({ ...this.state, holding, drivingHere, source: holding ? input.source : null, ...(startsHolding ? { problem: null } : {}) });
    }
  }

  private update(state: TakeoverState): void {
    this.state = state;
    this.listeners.forEach((listener) => listener(state));
  }

  private connect(): void {
    this.retryTimer = null;
    if (!this.active) return;
    this.update({ ...this.state, connection: "connecting" });
    const url = this.options.url ?? takeoverUrl(location, this.robotId);
    let socket: WebSocketLike;
    try {
      socket = (this.options.createSocket ?? ((u) => new WebSocket(u)))(url);
    } catch (error) {
      this.closed(false, 0, error instanceof Error ? error.message : "cannot open the socket");
      return;
    }
    let opened = false;
    socket.onopen = () => {
      opened = true;
      this.attempt = 0;
      this.sent = NOT_SENT; // a new socket gets the held input at once
      this.update({ ...this.state, connection: "open", problem: null });
    };
    socket.onmessage = (event) => this.receive(event.data);
    socket.onclose = (event) => {
      if (this.socket !== socket) return;
      detach(socket);
      this.socket = null;
      this.closed(opened, event.code, event.reason);
    };
    socket.onerror = () => undefined; // the close event follows and does the work
    this.socket = socket;
  }

  private receive(data: unknown): void {
    if (typeof data !== "string") return;
    try {
      const message = JSON.parse(data) as { type?: unknown; message?: unknown };
      if (message.type === "error" && typeof message.message === "string") this.update({ ...this.state, problem: message.message });
    } catch {
      // not JSON: ignored, as the feed ignores what it does not know
    }
  }

  private closed(opened: boolean, code: number, reason: string): void {
    if (!this.active) return;
    const check = this.options.checkRefusal ?? (() => auth.socketRefusal("operator"));
    const retry = () => {
      if (!this.active) return;
      const delay = backoffDelay(this.attempt, this.options.random);
      this.attempt += 1;
      this.update({ ...this.state, connection: "lost", problem: `takeover unavailable (${describeClose(code, reason)}): retrying` });
      this.retryTimer = setTimeout(() => this.connect(), delay);
    };
    if (opened) {
      retry();
      return;
    }
    // Refused before it opened: the operator role may be what is missing (a viewer watches only).
    check().then(
      (refused) => {
        if (!this.active || this.socket !== null) return;
        if (refused === null) retry();
        else this.update({ ...this.state, connection: "refused", problem: `taking over needs more: ${refused}` });
      },
      () => retry(),
    );
  }

  private closeSocket(): void {
    const socket = this.socket;
    this.socket = null;
    if (socket) {
      detach(socket);
      socket.close(1000, "run over");
    }
  }
}

function detach(socket: WebSocketLike): void {
  socket.onopen = socket.onmessage = socket.onclose = socket.onerror = null;
}
