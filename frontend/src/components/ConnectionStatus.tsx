import { BUSY_TEXT, UNREACHABLE_TEXT, connectionText } from "../teleop/connectionText";
import type { ConnectionState } from "../teleop/socket";

export function ConnectionStatus({
  state,
  rttMs,
  onRetry,
}: {
  state: ConnectionState;
  rttMs: number | null;
  onRetry: () => void;
}) {
  const text = connectionText(state);
  const problem =
    state.kind === "refused" ? "unreachable" : text === BUSY_TEXT ? "busy" : text === UNREACHABLE_TEXT ? "unreachable" : null;
  return (
    <div class={`connection ${problem ? `banner banner-${problem}` : state.kind}`} role={problem ? "alert" : "status"}>
      <span data-testid="connection-status">{text}</span>
      {state.kind === "connected" && rttMs !== null && (
        <span class="muted" data-testid="connection-rtt">
          {" "}
          · round trip {rttMs.toFixed(0)} ms
        </span>
      )}
      {state.kind === "unreachable" && <span class="muted"> ({state.reason})</span>}
      {problem && (
        <button type="button" class="small" onClick={onRetry} data-testid="reconnect-button">
          Retry now
        </button>
      )}
    </div>
  );
}
