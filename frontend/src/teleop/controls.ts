// Which capture buttons are usable in each recording state (docs/protocol.md,
// "Recording states"). Disabled buttons spare the operator the server's error replies.
import type { RecordingState } from "./protocol";

export interface ControlsEnabled {
  record: boolean;
  stop: boolean;
  save: boolean;
  discard: boolean;
  /** Task and start pickers, and reset: only between takes. */
  setup: boolean;
}

export const ALL_DISABLED: ControlsEnabled = { record: false, stop: false, save: false, discard: false, setup: false };

/**
 * idle: record; recording/paused: stop, save, discard; stopped: save, discard.
 * Nothing while disconnected (no telemetry yet) or while a save/discard is in flight
 * (a second click would answer "no take to save").
 */
export function controlsEnabled(
  state: RecordingState | undefined,
  options: { connected: boolean; busy?: boolean } = { connected: true },
): ControlsEnabled {
  if (!options.connected || state === undefined || options.busy) return ALL_DISABLED;
  switch (state) {
    case "idle":
      return { record: true, stop: false, save: false, discard: false, setup: true };
    case "recording":
    case "paused":
      return { record: false, stop: true, save: true, discard: true, setup: false };
    case "stopped":
      return { record: false, stop: false, save: true, discard: true, setup: false };
    default:
      return ALL_DISABLED;
  }
}
