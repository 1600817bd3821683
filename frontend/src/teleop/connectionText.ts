import type { ConnectionState } from "./socket";

export const BUSY_TEXT = "Studio busy: another tab is driving the robot";
export const UNREACHABLE_TEXT = "Server unreachable — retrying…";

/** A handshake the studio refused, and why ("not signed in"). */
export function refusedText(reason: string): string {
  return `The studio refused the connection: ${reason}`;
}

/** The words of data-testid="connection-status" for each state. */
export function connectionText(state: ConnectionState): string {
  switch (state.kind) {
    case "connected":
      return "connected";
    case "busy":
      return BUSY_TEXT;
    case "unreachable":
      return UNREACHABLE_TEXT;
    case "refused":
      return refusedText(state.reason);
    case "connecting":
      // While retrying, keep saying what is wrong rather than flicker to "connecting…".
      if (state.retrying === "busy") return BUSY_TEXT;
      if (state.retrying === "unreachable") return UNREACHABLE_TEXT;
      return "connecting…";
  }
}
