// A robot's live feed (`/ws/robots/{id}/live`) as the Robot page uses it: one socket per
// watched robot, reconnecting with backoff; messages folded into a LiveView and the
// framing-error series; camera frames handed to whoever shows them.
import { type WebSocketLike, backoffDelay, describeClose } from "../teleop/socket";
import { ErrorSeries } from "./framingErrors";
import { type Camera, CLOSE_NOT_FOUND, type LiveMessage, liveUrl, parseFrame, parseLiveMessage } from "./liveMessages";
import { EMPTY_VIEW, type LiveView, applyLiveMessage } from "./liveView";
import { auth } from "../auth/session";

export type LiveConnection =
  | { kind: "connecting"; attempt: number }
  /** The feed answered its first `status`. */
  | { kind: "connected" }
  | { kind: "lost"; retryInMs: number; reason: string }
  /** No such robot (closed with 4404): no retrying. */
  | { kind: "not_found"; reason: string }
  /** The studio refused the handshake, and why ("not signed in"): no retrying. */
  | { kind: "refused"; reason: string };

export interface LiveSocketOptions {
  url: string;
  createSocket?: (url: string) => WebSocketLike;
  onConnection?: (state: LiveConnection) => void;
  onMessage?: (message: LiveMessage) => void;
  onFrame?: (camera: Camera, jpeg: Blob) => void;
  random?: () => number;
  /** As TeleopSocketOptions.checkRefusal: why a socket that closed before it opened was refused. */
  checkRefusal?: () => Promise<string | null>;
}

/** The socket: it only receives (the server ignores what a browser sends). */
export class LiveSocket {
  private socket: WebSocketLike | null = null;
  private running = false;
  private attempt = 0;
  private retryTimer: ReturnType<typeof setTimeout> | null = null;
  private state: LiveConnection = { kind: "connecting", attempt: 0 };
  private generation = 0;

  constructor(private readonly options: LiveSocketOptions) {}

  get connection(): LiveConnection {
    return this.state;
  }

  start(): void {
    if (this.running) return;
    this.running = true;
    this.attempt = 0;
    this.connect();
  }

  stop(): void {
    this.running = false;
    if (this.retryTimer !== null) clearTimeout(this.retryTimer);
    this.retryTimer = null;
    const socket = this.socket;
    this.socket = null;
    if (socket) {
      detach(socket);
      socket.close(1000, "page closed");
    }
  }

  private setState(state: LiveConnection): void {
    this.state = state;
    this.options.onConnection?.(state);
  }

  private connect(): void {
    this.retryTimer = null;
    this.setState({ kind: "connecting", attempt: this.attempt });
    let socket: WebSocketLike;
    try {
      socket = (this.options.createSocket ?? ((u) => new WebSocket(u)))(this.options.url);
    } catch (error) {
      this.closed(0, error instanceof Error ? error.message : "cannot open the socket");
      return;
    }
    const generation = ++this.generation;
    let opened = false;
    // ArrayBuffer, not Blob: the camera tag is then read at once, without an async read.
    socket.binaryType = "arraybuffer";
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
      const check = this.options.checkRefusal;
      if (opened || !check) {
        this.closed(event.code, event.reason);
        return;
      }
      // Refused before it opened (not signed in?): the server says who we are.
      const stale = () => !this.running || generation !== this.generation;
      check().then(
        (refused) => {
          if (stale()) return;
          if (refused === null) this.closed(event.code, event.reason);
          else {
            this.running = false;
            this.setState({ kind: "refused", reason: refused });
          }
        },
        () => {
          if (!stale()) this.closed(event.code, event.reason);
        },
      );
    };
    socket.onerror = () => undefined; // the close event follows and does the work
    this.socket = socket;
  }

  private receive(data: unknown): void {
    if (typeof data === "string") {
      const message = parseLiveMessage(data);
      if (!message) return;
      if (message.type === "status" && this.state.kind !== "connected") {
        this.attempt = 0;
        this.setState({ kind: "connected" });
      }
      this.options.onMessage?.(message);
    } else if (data instanceof ArrayBuffer) {
      const frame = parseFrame(data);
      if (frame) this.options.onFrame?.(frame.camera, frame.jpeg);
    }
  }

  private closed(code: number, reason: string): void {
    if (!this.running) return;
    if (code === CLOSE_NOT_FOUND) {
      this.running = false;
      this.setState({ kind: "not_found", reason: reason || "no such robot" });
      return;
    }
    const delay = backoffDelay(this.attempt, this.options.random);
    this.attempt += 1;
    this.setState({ kind: "lost", retryInMs: delay, reason: describeClose(code, reason) });
    this.retryTimer = setTimeout(() => this.connect(), delay);
  }
}

function detach(socket: WebSocketLike): void {
  socket.onopen = socket.onmessage = socket.onclose = socket.onerror = null;
}

export interface LiveState {
  connection: LiveConnection;
  view: LiveView;
}

/** Step messages come at 30 Hz or faster: the page re-renders for them at most this often. */
export const RENDER_PERIOD_MS = 100;

type Listener = (state: LiveState) => void;
type FrameListener = (jpeg: Blob) => void;

/** One robot's live session: the socket, the folded view, the error series, the frames. */
export class RobotLive {
  readonly series = new ErrorSeries();
  private state: LiveState = { connection: { kind: "connecting", attempt: 0 }, view: EMPTY_VIEW };
  private readonly listeners = new Set<Listener>();
  private readonly frameListeners: Record<Camera, Set<FrameListener>> = { real: new Set(), sim: new Set() };
  private readonly socket: LiveSocket;
  private flushTimer: ReturnType<typeof setTimeout> | null = null;
  private lastNotifiedAt = 0;

  constructor(
    readonly robotId: number,
    options: {
      createSocket?: (url: string) => WebSocketLike;
      url?: string;
      now?: () => number;
      checkRefusal?: () => Promise<string | null>;
    } = {},
  ) {
    const now = options.now ?? Date.now;
    this.socket = new LiveSocket({
      url: options.url ?? liveUrl(location, robotId),
      ...(options.createSocket ? { createSocket: options.createSocket } : {}),
      // A live feed only needs the viewer role: a refusal means not signed in.
      checkRefusal: options.checkRefusal ?? (() => auth.socketRefusal("viewer")),
      onConnection: (connection) => this.update({ ...this.state, connection }, true),
      onMessage: (message) => {
        if (message.type === "step") this.series.push(message);
        const view = applyLiveMessage(this.state.view, message, now());
        this.update({ ...this.state, view }, message.type !== "step");
      },
      onFrame: (camera, jpeg) => this.frameListeners[camera].forEach((listener) => listener(jpeg)),
    });
  }

  getState(): LiveState {
    return this.state;
  }

  subscribe(listener: Listener): () => void {
    this.listeners.add(listener);
    return () => this.listeners.delete(listener);
  }

  onFrame(camera: Camera, listener: FrameListener): () => void {
    this.frameListeners[camera].add(listener);
    return () => this.frameListeners[camera].delete(listener);
  }

  start(): void {
    this.socket.start();
  }

  stop(): void {
    this.socket.stop();
    if (this.flushTimer !== null) clearTimeout(this.flushTimer);
    this.flushTimer = null;
  }

  private update(state: LiveState, urgent: boolean): void {
    this.state = state;
    const now = Date.now();
    if (urgent || now - this.lastNotifiedAt >= RENDER_PERIOD_MS) {
      if (this.flushTimer !== null) clearTimeout(this.flushTimer);
      this.flushTimer = null;
      this.notify(now);
    } else if (this.flushTimer === null) {
      this.flushTimer = setTimeout(() => {
        this.flushTimer = null;
        this.notify(Date.now());
      }, RENDER_PERIOD_MS - (now - this.lastNotifiedAt));
    }
  }

  private notify(now: number): void {
    this.lastNotifiedAt = now;
    this.listeners.forEach((listener) => listener(this.state));
  }
}
