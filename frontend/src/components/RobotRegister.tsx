import { useState } from "preact/hooks";
import { errorMessage } from "../api/client";
import { createRobot } from "../api/robots";
import type { RobotBackend, RobotCreated } from "../api/types";
import { agentCommand } from "../robot/robots";
import { useBlocked } from "../auth/useAuth";

const BACKENDS: { value: RobotBackend; label: string }[] = [
  { value: "twin", label: "twin (the simulated robot)" },
  { value: "ros2", label: "ros2 (a real ROSbot)" },
];

/** Register a robot: its name and backend; the answer's token is shown by TokenReveal. */
export function RobotRegister({ onCreated }: { onCreated: (created: RobotCreated) => void }) {
  const [name, setName] = useState("");
  const [backend, setBackend] = useState<RobotBackend>("twin");
  const [busy, setBusy] = useState(false);
  const [error, setError] = useState<string | null>(null);
  const blocked = useBlocked("admin");

  const submit = async (event: Event) => {
    event.preventDefault();
    setError(null);
    setBusy(true);
    try {
      onCreated(await createRobot(name, backend));
      setName("");
    } catch (e) {
      setError(`Could not register the robot: ${errorMessage(e)}`);
    } finally {
      setBusy(false);
    }
  };

  if (blocked !== null) {
    return (
      <p class="muted" data-testid="robot-register-blocked">
        Registering a robot {blocked}.
      </p>
    );
  }
  return (
    <form class="row robot-register" onSubmit={(e) => void submit(e)}>
      <label>
        name
        <input data-testid="robot-name" value={name} maxLength={64} placeholder="rosie" onInput={(e) => setName(e.currentTarget.value)} />
      </label>
      <label>
        backend
        <select data-testid="robot-backend" value={backend} onChange={(e) => setBackend(e.currentTarget.value as RobotBackend)}>
          {BACKENDS.map((b) => (
            <option key={b.value} value={b.value}>
              {b.label}
            </option>
          ))}
        </select>
      </label>
      <button type="submit" class="primary" data-testid="robot-register" disabled={busy || name.trim() === ""}>
        Register robot
      </button>
      {error && (
        <div class="notice error wide" role="alert" data-testid="robot-register-error">
          {error}
        </div>
      )}
    </form>
  );
}

/** A robot's token, shown the one time the server answers it, with the command to run on the robot. */
export function TokenReveal({ created, onDismiss }: { created: RobotCreated; onDismiss: () => void }) {
  const [copied, setCopied] = useState<string | null>(null);
  const command = agentCommand(created.token, location.origin, created.name, created.backend);
  const copy = async () => {
    try {
      await navigator.clipboard.writeText(command);
      setCopied("Copied.");
    } catch (e) {
      // Plain-http studios on another host have no clipboard API: select it for Ctrl-C instead.
      const code = document.querySelector<HTMLElement>('[data-testid="agent-command"]');
      if (code) window.getSelection()?.selectAllChildren(code);
      setCopied(`The browser refused the clipboard (${errorMessage(e)}): the command is selected, press Ctrl-C.`);
    }
  };
  return (
    <div class="token-reveal" role="status" data-testid="token-reveal" data-robot-id={created.id}>
      <p>
        The token of <strong>{created.name}</strong> (robot {created.id}), shown <strong>this once</strong>: store it on
        the robot now.
      </p>
      <code class="token" data-testid="robot-token">
        {created.token}
      </code>
      <p class="muted">Start the robot's agent with:</p>
      <pre class="command" data-testid="agent-command">
        {command}
      </pre>
      <div class="row">
        <button type="button" class="small" data-testid="copy-command" onClick={() => void copy()}>
          Copy command
        </button>
        <button type="button" class="small" data-testid="token-dismiss" onClick={onDismiss}>
          I stored it: hide
        </button>
        {copied && <span class="muted">{copied}</span>}
      </div>
    </div>
  );
}
