// Keyboard fallback: held keys → Gamepad-API-style axes, so the server maps them
// exactly like a pad (docs/protocol.md). The bindings are pure functions; `HeldDriveKeys`
// tracks which keys are held on the page, for capture (./client.ts) and for taking over a
// running robot (../robot/takeover.ts) alike: one set of rules for every page that drives.

/** Physical key codes (KeyboardEvent.code), so WASD stays put on AZERTY and others. */
export type DriveKey = "KeyW" | "KeyS" | "KeyA" | "KeyD" | "ArrowLeft" | "ArrowRight" | "ArrowUp" | "ArrowDown";

interface Binding {
  axis: 0 | 1 | 2 | 3;
  value: -1 | 1;
}

/**
 * Standard layout: axis 0 left x, 1 left y (up is -1), 2 right x, 3 right y (up is -1).
 * W drives forward = stick up = axis 1 at -1; A steers left = axis 0 at -1.
 */
export const KEY_BINDINGS: Readonly<Record<DriveKey, Binding>> = {
  KeyW: { axis: 1, value: -1 },
  KeyS: { axis: 1, value: 1 },
  KeyA: { axis: 0, value: -1 },
  KeyD: { axis: 0, value: 1 },
  ArrowLeft: { axis: 2, value: -1 },
  ArrowRight: { axis: 2, value: 1 },
  ArrowUp: { axis: 3, value: -1 },
  ArrowDown: { axis: 3, value: 1 },
};

/** What the on-screen help lists (data-testid="keyboard-help"). */
export const KEY_HELP: readonly { keys: string; action: string }[] = [
  { keys: "W / S", action: "throttle forward / back" },
  { keys: "A / D", action: "steer left / right" },
  { keys: "← / →", action: "pan left / right (Full task)" },
  { keys: "↑ / ↓", action: "tilt up / down (Full task)" },
  { keys: "any drive key held", action: "dead-man: release all and the robot stops" },
];

const KEY_FALLBACK: Readonly<Record<string, DriveKey>> = {
  w: "KeyW",
  s: "KeyS",
  a: "KeyA",
  d: "KeyD",
  arrowleft: "ArrowLeft",
  arrowright: "ArrowRight",
  arrowup: "ArrowUp",
  arrowdown: "ArrowDown",
};

/** The drive key of a keyboard event, or null. Uses `code`, falling back to `key` (synthetic events may lack `code`). */
export function driveKeyOf(event: { code?: string; key?: string }): DriveKey | null {
  if (event.code && event.code in KEY_BINDINGS) return event.code as DriveKey;
  const key = event.key?.toLowerCase();
  return key && key in KEY_FALLBACK ? (KEY_FALLBACK[key] ?? null) : null;
}

/** Axes 0..3 for the held keys; opposite keys cancel to 0, nothing held is all 0. */
export function keysToAxes(held: Iterable<DriveKey>): [number, number, number, number] {
  const axes: [number, number, number, number] = [0, 0, 0, 0];
  for (const key of new Set(held)) {
    const binding = KEY_BINDINGS[key];
    axes[binding.axis] += binding.value;
  }
  // -0 would print as "-0.00" and compares unequal in change detection; normalise it.
  return axes.map((a) => (a === 0 ? 0 : Math.max(-1, Math.min(1, a)))) as [number, number, number, number];
}

/** True when typing goes to a form field: those keystrokes must never drive the robot. */
export function isEditableTarget(target: EventTarget | null): boolean {
  if (!target || typeof target !== "object") return false;
  const element = target as { tagName?: string; isContentEditable?: boolean; type?: string };
  if (element.isContentEditable) return true;
  const tag = element.tagName?.toUpperCase();
  if (tag === "TEXTAREA" || tag === "SELECT") return true;
  if (tag === "INPUT") {
    const type = (element.type ?? "text").toLowerCase();
    return !["checkbox", "radio", "button", "submit", "reset", "range"].includes(type);
  }
  return false;
}

/** Where key events come from: `window` and `document` in the browser, stand-ins in tests. */
export interface KeyEventSources {
  window: Pick<EventTarget, "addEventListener" | "removeEventListener">;
  document: Pick<EventTarget, "addEventListener" | "removeEventListener">;
}

export interface HeldDriveKeysOptions {
  /** Called whenever the held keys change, within the key's own event (so the robot reacts at once). */
  onChange: () => void;
  /** Whether a key pressed now may drive (capture: only while its page is shown); always by default. */
  accepts?: () => boolean;
  sources?: () => KeyEventSources;
}

/**
 * The drive keys held on the page. A key pressed with Ctrl, Cmd or Alt (a shortcut), or
 * typed into a form field, never drives; a drive key's default is prevented (arrows would
 * scroll the page). Every key counts as released when the window loses focus or the tab
 * is hidden: a key let go meanwhile never sends keyup, and a held W must not drive on
 * forever after an alt-tab.
 */
export class HeldDriveKeys {
  private readonly held = new Set<DriveKey>();
  private listening: KeyEventSources | null = null;

  constructor(private readonly options: HeldDriveKeysOptions) {}

  /** Start listening (idempotent). */
  attach(): void {
    if (this.listening) return;
    const sources = (this.options.sources ?? (() => ({ window, document })))();
    sources.window.addEventListener("keydown", this.onKeyDown as EventListener);
    sources.window.addEventListener("keyup", this.onKeyUp as EventListener);
    sources.window.addEventListener("blur", this.release);
    sources.document.addEventListener("visibilitychange", this.release);
    this.listening = sources;
  }

  /** Stop listening and forget the held keys, without a change call (the caller is stopping). */
  detach(): void {
    const sources = this.listening;
    this.listening = null;
    this.held.clear();
    if (!sources) return;
    sources.window.removeEventListener("keydown", this.onKeyDown as EventListener);
    sources.window.removeEventListener("keyup", this.onKeyUp as EventListener);
    sources.window.removeEventListener("blur", this.release);
    sources.document.removeEventListener("visibilitychange", this.release);
  }

  /** Let go of every key (one change call if any was held). */
  readonly release = (): void => {
    if (this.held.size === 0) return;
    this.held.clear();
    this.options.onChange();
  };

  /** Axes 0..3 of the keys held now (keysToAxes). */
  axes(): [number, number, number, number] {
    return keysToAxes(this.held);
  }

  get anyHeld(): boolean {
    return this.held.size > 0;
  }

  private readonly onKeyDown = (event: KeyboardEvent): void => {
    if (this.options.accepts && !this.options.accepts()) return;
    if (event.ctrlKey || event.metaKey || event.altKey || isEditableTarget(event.target)) return;
    const key = driveKeyOf(event);
    if (!key) return;
    event.preventDefault();
    this.held.add(key);
    this.options.onChange();
  };

  private readonly onKeyUp = (event: KeyboardEvent): void => {
    const key = driveKeyOf(event);
    if (key && this.held.delete(key)) this.options.onChange();
  };
}
