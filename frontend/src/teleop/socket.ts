// The /ws/teleop connection: JSON text frames both ways, binary JPEG frames from the
// server, and automatic reconnection with exponential backoff. The socket says
// "connected" only once the server's `hello` arrived: a busy studio accepts the
// socket, answers an error and closes it with 4409, and that must not flash "connected".
// A handshake the studio refuses (not signed in, a role too low, another site's page)
// closes before it opens, and the browser tells no more than that: `checkRefusal` asks
// the server who we are, and a refusal it explains stops the retrying until retryNow().
import {
  CLOSE_BUSY,
  CLOSE_TOO_BIG,
  MAX_MESSAGE_BYTES,
  parseServerMessage,
  type ClientMessage,
  type ServerMessage,
} from "./protocol";

export type ConnectionState =
  /** `retrying`: what went wrong last time (the banner keeps saying it while retrying). */
  | { kind: "connecting"; attempt: number; retrying: "busy" | "unreachable" | null }
  | { kind: "connected" }
  | { kind: "unreachable"; retryInMs: number; reason: string }
  | { kind: "busy"; retryInMs: number }
  /** The studio refused the handshake, and why ("not signed in"): no retrying. */
  | { kind: "refused"; reason: string };

/** The bits of the browser WebSocket this client uses (tests pass a fake). */
export interface WebSocketLike {
  readonly readyState: number;
  binaryType: BinaryType;
  onopen: ((event: Event) => void) | null;
  onmessage: ((event: MessageEvent) => void) | null;
  onclose: ((event: CloseEvent) => void) | null;
  onerror: ((event: Event) => void) | null;
  send(data: string): void;
  close(code?: number, reason?: string): void;
}

export interface TeleopSocketOptions {
  url: string | (() => string);
  createSocket?: (url: string) => WebSocketLike;
  onStatus?: (state: ConnectionState) => void;
  onMessage?: (message: ServerMessage) => void;
  onFrame?: (frame: Blob) => void;
  /** Jitter source, [0, 1). */
  random?: () => number;
  /** With no frame from the server for this long, the connection counts as dead. */
  watchdogMs?: number;
  /**
   * Called when a socket closed before it opened: why the studio refused it ("not signed
   * in"), or null when that is not known (then it retries as for any lost connection).
   */
  checkRefusal?: () => Promise<string | null>;
}

const OPEN = 1;
export const BACKOFF_BASE_MS = 500;
export const BACKOFF_MAX_MS = 10_000;
/** A busy studio frees up when the other tab goes: poll it gently. */
export const BUSY_RETRY_MS = 3_000;
/** Telemetry comes at 30 Hz; 3 s of silence means the server or the network is gone. */
export const DEFAULT_WATCHDOG_MS = 3_000;

/** ws:// or wss:// to /ws/teleop on the page's own host (the UI is served by the studio). */
export function teleopUrl(loc: { protocol: string; host: string }): string {
  const scheme = loc.protocol === "https:" ? "wss:" : "ws:";
  return `${scheme}//${loc.host}/ws/teleop`;
}

/**
 * Delay before reconnect attempt `attempt` (0-based): 0.5 s, 1 s, 2 s, 4 s, 8 s, then
 * 10 s, each ±20% so that several clients do not retry in lockstep.
 */
export function backoffDelay(attempt: number, random: () => number = Math.random): number {
  const exact = Math.min(BACKOFF_MAX_MS, BACKOFF_BASE_MS * 2 ** Math.max(0, attempt));
  return Math.round(exact * (0.8 + 0.4 * random()));
}

/** Why a close code means what it does, in words for the banner. */
export function describeClose(code: number, reason: string): string {
  if (code === CLOSE_TOO_BIG) return reason || `a message was over ${MAX_MESSAGE_BYTES} bytes`;
  if (code === 1006 || code === 0) return "connection lost";
  if (code === 1001 || code === 1012) return "the server stopped or is restarting";
  return reason || `closed (${code})`;
}

export class TeleopSocket {
  private socket: WebSocketLike | null = null;
  private running = false;
  private attempt = 0;
  private busy = false;
  private retryTimer: ReturnType<typeof setTimeout> | null = null;
  private watchdogTimer: ReturnType<typeof setInterval> | null = null;
  private lastHeardAt = 0;
  private lastProblem: "busy" | "unreachable" | null = null;
  private state: ConnectionState = { kind: "connecting", attempt: 0, retrying: null };
  /** Counts sockets, so that an answer about an old one is ignored. */
  private generation = 0;

  constructor(private readonly options: TeleopSocketOptions) {}

  get status(): ConnectionState {
    return this.state;
  }

  get connected(): boolean {
    return this.state.kind === "connected" && this.socket?.readyState === OPEN;
  }

  /** Connect, and keep reconnecting until stop(). Idempotent. */
  start(): void {
    if (this.running) return;
    this.running = true;
    this.attempt = 0;
    this.lastProblem = null;
    this.connect();
    const watchdogMs = this.options.watchdogMs ?? DEFAULT_WATCHDOG_MS;
    this.watchdogTimer = setInterval(() => {
      if (this.state.kind === "connected" && Date.now() - this.lastHeardAt > watchdogMs) {
        this.drop(1006, "no telemetry from the server");
      }
    }, Math.max(100, Math.floor(watchdogMs / 3)));
  }

  stop(): void {
    this.running = false;
    if (this.retryTimer !== null) clearTimeout(this.retryTimer);
    if (this.watchdogTimer !== null) clearInterval(this.watchdogTimer);
    this.retryTimer = this.watchdogTimer = null;
    const socket = this.socket;
    this.socket = null;
    if (socket) {
      detach(socket);
      socket.close(1000, "client closed");
    }
  }

  /** Reconnect now instead of waiting for the backoff (the banner's "retry" button, or
   * signing in after a refusal). */
  retryNow(): void {
    if (!this.running || this.socket) return;
    if (this.retryTimer !== null) clearTimeout(this.retryTimer);
    this.retryTimer = null;
    this.connect();
  }

  /**
   * Send one message; false when not connected or when it would be over the
   * server's 16 KiB limit (which would close the socket with 1009).
   */
  send(message: ClientMessage): boolean {
    const socket = this.socket;
    if (!socket || socket.readyState !== OPEN) return false;
    const text = JSON.stringify(message);
    if (new TextEncoder().encode(text).length > MAX_MESSAGE_BYTES) return false;
    socket.send(text);
    return true;
  }

  private setState(state: ConnectionState): void {
    this.state = state;
    this.options.onStatus?.(state);
  }

  private connect(): void {
    this.retryTimer = null;
    this.busy = false;
    this.setState({ kind: "connecting", attempt: this.attempt, retrying: this.lastProblem });
    const url = typeof this.options.url === "function" ? this.options.url() : this.options.url;
    let socket: WebSocketLike;
    try {
      socket = (this.options.createSocket ?? ((u) => new WebSocket(u)))(url);
    } catch (error) {
      this.scheduleReconnect(0, error instanceof Error ? error.message : "cannot open the socket");
      return;
    }
    const generation = ++this.generation;
    let opened = false;
    socket.binaryType = "blob";
    socket.onopen = () => {
      opened = true;
    };
    socket.onmessage = (event) => {
      opened = true; // a socket that brought a message was open, whatever onopen said
      this.receive(event.data);
    };
    socket.onclose = (event) => {
      if (this.socket !== socket) return;
      detach(socket);
      this.socket = null;
      if (opened || !this.options.checkRefusal) this.scheduleReconnect(event.code, event.reason);
      else this.closedBeforeOpen(generation, event.code, event.reason, this.options.checkRefusal);
    };
    // An error is always followed by a close event, which does the work.
    socket.onerror = () => undefined;
    this.socket = socket;
  }

  private receive(data: unknown): void {
    this.lastHeardAt = Date.now();
    if (typeof data === "string") {
      const message = parseServerMessage(data);
      if (!message) return;
      if (message.type === "hello") {
        this.attempt = 0;
        this.lastProblem = null;
        this.setState({ kind: "connected" });
      } else if (message.type === "error" && message.about === "connect") {
        this.busy = true; // the 4409 close follows
      }
      this.options.onMessage?.(message);
    } else if (data instanceof Blob) {
      // The type makes the object URL an image/jpeg for <img>, whatever the browser guessed.
      this.options.onFrame?.(data.type === "image/jpeg" ? data : data.slice(0, data.size, "image/jpeg"));
    } else if (data instanceof ArrayBuffer) {
      this.options.onFrame?.(new Blob([data], { type: "image/jpeg" }));
    }
  }

  /** Give up on the current socket without waiting for a close handshake that may never come. */
  private drop(code: number, reason: string): void {
    const socket = this.socket;
    if (!socket) return;
    detach(socket);
    this.socket = null;
    try {
      socket.close(4000, reason.slice(0, 100));
    } catch {
      // already closing
    }
    this.scheduleReconnect(code, reason);
  }

  /** The handshake failed: refused (say why, stop) or the studio is away (retry). */
  private closedBeforeOpen(generation: number, code: number, reason: string, check: () => Promise<string | null>): void {
    const stale = () => !this.running || generation !== this.generation || this.socket !== null;
    check().then(
      (refused) => {
        if (stale()) return;
        if (refused === null) {
          this.scheduleReconnect(code, reason);
          return;
        }
        this.lastProblem = null;
        this.setState({ kind: "refused", reason: refused });
      },
      () => {
        if (!stale()) this.scheduleReconnect(code, reason);
      },
    );
  }

  private scheduleReconnect(code: number, reason: string): void {
    if (!this.running) return;
    const busy = this.busy || code === CLOSE_BUSY;
    const delay = busy
      ? Math.max(BUSY_RETRY_MS, backoffDelay(this.attempt, this.options.random))
      : backoffDelay(this.attempt, this.options.random);
    this.attempt += 1;
    this.lastProblem = busy ? "busy" : "unreachable";
    this.setState(
      busy ? { kind: "busy", retryInMs: delay } : { kind: "unreachable", retryInMs: delay, reason: describeClose(code, reason) },
    );
    this.retryTimer = setTimeout(() => this.connect(), delay);
  }
}

function detach(socket: WebSocketLike): void {
  socket.onopen = socket.onmessage = socket.onclose = socket.onerror = null;
}
