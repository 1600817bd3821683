import { DEFAULT_DEADZONE, type PadState, axisDisplay, deadmanHeld, formatAxes } from "../teleop/gamepad";
import type { InputState } from "../teleop/protocol";
import { KEY_HELP } from "../teleop/keyboard";

const AXIS_NAMES = ["steer", "throttle", "pan", "tilt"];

export function GamepadStatus({
  pad,
  input,
  deadzone = DEFAULT_DEADZONE,
}: {
  pad: PadState | null;
  input: InputState | null;
  deadzone?: number;
}) {
  const axes = input?.axes ?? [0, 0, 0, 0];
  const deadman = input?.source === "keyboard" ? axes.some((a) => a !== 0) : deadmanHeld(input?.buttons ?? []);
  return (
    <section class="panel gamepad" data-testid="gamepad-status" data-connected={pad ? "true" : "false"}>
      <h3>Controller</h3>
      <div data-testid="gamepad-connection">
        {pad ? (
          <>
            Gamepad connected: <span data-testid="gamepad-id">{pad.id}</span>
            {pad.mapping !== "standard" && <span class="warn"> (non-standard layout: axes may be elsewhere)</span>}
          </>
        ) : (
          <>No gamepad connected — press a button on the pad, or drive with the keyboard</>
        )}
      </div>
      <div class="mono" data-testid="gamepad-axes">
        {formatAxes(axes)}
      </div>
      <div class="axes-bars" aria-hidden="true">
        {AXIS_NAMES.map((name, i) => {
          const shown = axisDisplay(axes[i] ?? 0, deadzone);
          return (
            <div class={`axis ${shown.inDeadzone ? "dead" : ""}`} key={name} title={`effective ${shown.effective.toFixed(2)}`}>
              <span class="axis-name">{name}</span>
              <span class="axis-track">
                <span class="axis-deadzone" style={{ left: `${50 - deadzone * 50}%`, width: `${deadzone * 100}%` }} />
                <span class="axis-value" style={{ left: `${50 + shown.raw * 50}%` }} />
              </span>
            </div>
          );
        })}
      </div>
      <div data-testid="gamepad-deadman" class={deadman ? "ok" : "muted"}>
        {deadman ? "dead-man held" : input?.source === "keyboard" ? "dead-man released (hold a drive key)" : "dead-man released (hold LB or RB)"}
      </div>
      <div class="muted" data-testid="input-source">
        sending: {input ? `${input.source}${input.connected ? "" : " (disconnected)"}` : "—"}
      </div>
    </section>
  );
}

export function KeyboardHelp() {
  return (
    <section class="panel keyboard-help" data-testid="keyboard-help">
      <h3>Keyboard</h3>
      <dl>
        {KEY_HELP.map(({ keys, action }) => (
          <div key={keys}>
            <dt>
              <kbd>{keys}</kbd>
            </dt>
            <dd>{action}</dd>
          </div>
        ))}
      </dl>
      <p class="muted">Keys drive only while focus is not in a text field.</p>
    </section>
  );
}
