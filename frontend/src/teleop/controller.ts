// Which controller drives, and what to tell the server, from one poll of the pad
// and the keyboard. Pure, so the unplug-mid-take rules are unit-tested.
import type { PadState } from "./gamepad";
import type { InputState, RecordingState } from "./protocol";

export interface PadTracking {
  /** The id of the last pad seen (sent with connected:false while it is gone). */
  lastPadId: string;
  /** A pad was connected during the take and is gone now: the take is paused. */
  lost: boolean;
}

export const INITIAL_TRACKING: PadTracking = { lastPadId: "", lost: false };

function inTake(state: RecordingState | undefined): boolean {
  return state === "recording" || state === "paused";
}

/**
 * Update the tracking after a poll. A pad that vanishes during a take (recording or
 * paused) counts as lost until it is back or the take ends; outside a take the pad
 * is forgotten and the keyboard takes over (so a later keyboard-only take is never
 * paused by a pad that went away before it).
 */
export function trackPad(prev: PadTracking, pad: PadState | null, state: RecordingState | undefined): PadTracking {
  if (pad) return { lastPadId: pad.id, lost: false };
  if (!inTake(state)) return INITIAL_TRACKING;
  return { lastPadId: prev.lastPadId, lost: prev.lastPadId !== "" };
}

/**
 * What to send: a pad if present, else the keyboard. Keys held override a pad, so
 * the operator can always take over from the keyboard. A lost pad sends
 * connected:false with zero axes: the server pauses the take and moves nothing.
 */
export function decideInput(
  pad: PadState | null,
  keyAxes: readonly number[],
  tracking: PadTracking,
): InputState {
  const keysHeld = keyAxes.some((a) => a !== 0);
  if (tracking.lost) {
    return { axes: [0, 0, 0, 0], buttons: [], source: "gamepad", connected: false, pad: tracking.lastPadId };
  }
  if (pad && !keysHeld) {
    return { axes: pad.axes, buttons: pad.buttons, source: "gamepad", connected: true, pad: pad.id };
  }
  return { axes: [...keyAxes], buttons: [], source: "keyboard", connected: true, pad: "" };
}

/** Whether two input states would drive the robot the same (the keep-alive then suffices). */
export function sameInput(a: InputState | null, b: InputState): boolean {
  if (!a) return false;
  return (
    a.source === b.source &&
    a.connected === b.connected &&
    a.pad === b.pad &&
    a.axes.length === b.axes.length &&
    a.axes.every((v, i) => v === b.axes[i]) &&
    a.buttons.length === b.buttons.length &&
    a.buttons.every((v, i) => v === b.buttons[i])
  );
}
