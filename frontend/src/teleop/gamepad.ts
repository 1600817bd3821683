// Reading the browser Gamepad API: pick a pad, normalise its axes and buttons into
// the numbers the protocol accepts, and helpers to show them.
import { MAX_AXES, MAX_BUTTONS, clamp } from "./protocol";

/** The part of the Gamepad interface we read (lets tests pass plain objects). */
export interface PadLike {
  id: string;
  index: number;
  connected?: boolean;
  mapping?: string;
  axes: readonly number[];
  buttons: readonly { value: number; pressed: boolean }[];
}

export interface PadState {
  id: string;
  index: number;
  /** "standard" when the browser knows the layout; otherwise axes may be elsewhere. */
  mapping: string;
  axes: number[];
  buttons: number[];
}

/** LB and RB in the standard layout: either held lets the robot move. */
export const DEADMAN_BUTTONS = [4, 5] as const;
export const DEFAULT_DEADZONE = 0.12;

/** The first pad present: getGamepads() has null holes, and some browsers keep unplugged pads with connected=false. */
export function pickPad(pads: readonly (PadLike | null | undefined)[] | null | undefined): PadLike | null {
  if (!pads) return null;
  for (const pad of pads) {
    if (pad && pad.connected !== false) return pad;
  }
  return null;
}

/** Axes clamped to [-1, 1] and buttons to [0, 1] (a digital button may report value 0 while pressed). */
export function normalisePad(pad: PadLike): PadState {
  return {
    id: pad.id,
    index: pad.index,
    mapping: pad.mapping ?? "",
    axes: pad.axes.slice(0, MAX_AXES).map((a) => clamp(a, -1, 1)),
    buttons: pad.buttons.slice(0, MAX_BUTTONS).map((b) => clamp(Math.max(b.value, b.pressed ? 1 : 0), 0, 1)),
  };
}

/** Read the first pad from the browser, or null (no Gamepad API, none connected, or not allowed). */
export function readGamepad(nav: { getGamepads?: () => (PadLike | null)[] } = navigator as never): PadState | null {
  try {
    const pad = pickPad(nav.getGamepads?.() ?? null);
    return pad ? normalisePad(pad) : null;
  } catch {
    // getGamepads() throws where a permissions policy forbids gamepads.
    return null;
  }
}

/** Same rule as the server (value above 0.5 on LB or RB). */
export function deadmanHeld(buttons: readonly number[]): boolean {
  return DEADMAN_BUTTONS.some((i) => (buttons[i] ?? 0) > 0.5);
}

/**
 * The server's deadzone (app/teleop/mapping.py): 0 inside, rescaled outside so the
 * response starts from 0 at the edge. Shown on screen so the operator sees what
 * the robot will actually get from a drifting stick.
 */
export function applyDeadzone(value: number, deadzone: number = DEFAULT_DEADZONE): number {
  const magnitude = Math.abs(value);
  if (magnitude <= deadzone) return 0;
  const scaled = (Math.min(magnitude, 1) - deadzone) / (1 - deadzone);
  return value > 0 ? scaled : -scaled;
}

export interface AxisDisplay {
  raw: number;
  effective: number;
  inDeadzone: boolean;
}

export function axisDisplay(value: number, deadzone: number = DEFAULT_DEADZONE): AxisDisplay {
  const effective = applyDeadzone(value, deadzone);
  return { raw: value, effective, inDeadzone: effective === 0 };
}

/** "axes 0.00 -1.00 0.00 0.00" (first four axes; -0 prints as 0.00). */
export function formatAxes(axes: readonly number[], count = 4): string {
  const shown = Array.from({ length: count }, (_, i) => {
    const value = axes[i] ?? 0;
    const text = value.toFixed(2);
    return text === "-0.00" ? "0.00" : text;
  });
  return `axes ${shown.join(" ")}`;
}
