import { useEffect, useRef, useState } from "preact/hooks";
import { errorMessage } from "../api/client";
import { estopRobot } from "../api/robots";
import type { Robot } from "../api/types";
import { isEditableTarget } from "../teleop/keyboard";
import { useBlocked } from "../auth/useAuth";

interface Props {
  /** The robot shown on the page; with none, the stop goes to every online robot. */
  selected: Robot | null;
  robots: readonly Robot[];
}

interface Outcome {
  ok: boolean;
  text: string;
}

/**
 * The emergency stop: fixed on screen wherever the page is scrolled, and on the keyboard
 * (Escape anywhere, Space outside text fields) while the Robot page is open. Space is taken
 * even from a focused button: an unwanted stop is the safe way for a key to go wrong.
 */
export function EStopButton({ selected, robots }: Props) {
  const [outcome, setOutcome] = useState<Outcome | null>(null);
  const [busy, setBusy] = useState(false);
  const targets = selected ? [selected] : robots.filter((r) => r.online);
  // The e-stop needs the operator role (never more): a viewer is told so when pressing it.
  const blocked = useBlocked("operator");

  const stop = async () => {
    const robotsToStop = targets;
    if (blocked !== null) {
      setOutcome({ ok: false, text: `The e-stop ${blocked}: ask an operator to stop the robot.` });
      return;
    }
    if (robotsToStop.length === 0) {
      setOutcome({ ok: false, text: "No robot is online: nothing to stop." });
      return;
    }
    setBusy(true);
    const results = await Promise.allSettled(robotsToStop.map((r) => estopRobot(r.id, "e-stop button in the studio")));
    setBusy(false);
    const lines = results.map((result, i) => {
      const name = robotsToStop[i]?.name ?? "?";
      if (result.status === "rejected") return { ok: false, text: `${name}: ${errorMessage(result.reason)}` };
      const run = result.value.run_id === null ? "" : ` (run ${result.value.run_id})`;
      return { ok: true, text: `Stop sent to ${name}${run}` };
    });
    setOutcome({ ok: lines.every((l) => l.ok), text: lines.map((l) => l.text).join("; ") });
  };
  // The key handler is installed once; it calls the stop of the latest render (its targets).
  const latestStop = useRef(stop);
  latestStop.current = stop;

  useEffect(() => {
    const onKey = (event: KeyboardEvent) => {
      if (event.repeat || event.ctrlKey || event.metaKey || event.altKey) return;
      const space = event.key === " " || event.code === "Space";
      if (event.key !== "Escape" && !(space && !isEditableTarget(event.target))) return;
      event.preventDefault();
      void latestStop.current();
    };
    window.addEventListener("keydown", onKey);
    return () => window.removeEventListener("keydown", onKey);
  }, []);

  const who = selected ? selected.name : "every online robot";
  return (
    <div class="estop-dock">
      <button
        type="button"
        class="estop"
        data-testid="estop"
        aria-busy={busy}
        title={
          blocked
            ? `The e-stop ${blocked}`
            : `Emergency stop ${who} now (and cancel its campaign). Keys: Escape, or Space when not typing in a field.`
        }
        onClick={() => void stop()}
      >
        STOP
        <span class="estop-who">{who}</span>
      </button>
      {outcome && (
        <div class={`estop-result ${outcome.ok ? "ok" : "bad"}`} role={outcome.ok ? "status" : "alert"} data-testid="estop-result">
          {outcome.text}
        </div>
      )}
    </div>
  );
}
