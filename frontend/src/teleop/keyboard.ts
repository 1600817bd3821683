// Keyboard fallback: held keys → Gamepad-API-style axes, so the server maps them
// exactly like a pad (docs/protocol.md). Pure: the caller tracks which keys are held.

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
