import { useEffect, useState } from "preact/hooks";
import type { Policy, Robot, RunCreate } from "../api/types";
import { capabilitiesOf, defaultStart, deployConfirmation, deployOptionLabel, deployablePolicies, whyCannotRun } from "../robot/robots";
import { notReadyText } from "../training/policyMetrics";
import { DeployStatus } from "./RobotTable";
import { useBlocked } from "../auth/useAuth";

/** The longest run the server takes (RunCreate.max_seconds). */
const MAX_RUN_SECONDS = 600;

interface DeployProps {
  robot: Robot;
  policies: readonly Policy[] | null;
  policiesError: string | null;
  busy: boolean;
  /** `force`: the operator confirmed deploying a policy that is not ready. */
  onDeploy: (policyId: number, force: boolean) => void;
  onReloadPolicies: () => void;
}

/** Deploy a policy of the registry that runs the robot's task; one that is not ready
 * (PolicyPublic.ready) asks to confirm first, saying why, and only then is sent with `force`. */
export function RobotDeploy({ robot, policies, policiesError, busy, onDeploy, onReloadPolicies }: DeployProps) {
  const offered = policies ? deployablePolicies(policies, robot) : [];
  const [choice, setChoice] = useState<number | null>(null);
  // The policy whose deploy waits for the operator's confirmation.
  const [confirming, setConfirming] = useState<number | null>(null);
  // Until the operator picks one: the newest policy that is ready, else the newest.
  const preselected = offered.find((p) => p.ready)?.id ?? offered[0]?.id ?? null;
  const chosen = offered.some((p) => p.id === choice) ? choice : preselected;
  const chosenPolicy = offered.find((p) => p.id === chosen) ?? null;
  const question = chosenPolicy && confirming === chosenPolicy.id ? deployConfirmation(chosenPolicy) : null;
  const tasks = capabilitiesOf(robot).tasks;
  const blocked = useBlocked("admin");
  const deployedPolicy = policies?.find((p) => p.id === robot.deployed_policy_id) ?? null;
  const deployedNotReady = deployedPolicy && notReadyText(deployedPolicy);
  const press = () => {
    if (!chosenPolicy) return;
    if (deployConfirmation(chosenPolicy) === null) onDeploy(chosenPolicy.id, false);
    else setConfirming(chosenPolicy.id);
  };
  return (
    <section class="panel robot-deploy">
      <h3>Deploy a policy</h3>
      <div class="row">
        <label>
          policy {tasks.length > 0 && <span class="muted">(task {tasks.join(" or ")})</span>}
          <select
            data-testid="deploy-policy"
            value={chosen ?? ""}
            disabled={offered.length === 0}
            onChange={(e) => {
              setChoice(Number(e.currentTarget.value));
              setConfirming(null);
            }}
          >
            {offered.map((p) => (
              <option key={p.id} value={p.id} data-ready={p.ready ? "true" : "false"}>
                {deployOptionLabel(p)}
              </option>
            ))}
          </select>
        </label>
        <button
          type="button"
          class="primary"
          data-testid="deploy-button"
          disabled={busy || chosen === null || !robot.online || blocked !== null || question !== null}
          title={blocked ? `deploying ${blocked}` : robot.online ? undefined : "the robot is offline"}
          onClick={press}
        >
          Deploy
        </button>
        <button type="button" class="small" data-testid="policies-reload" title="Fetch the registry's policies again" onClick={onReloadPolicies}>
          Reload
        </button>
      </div>
      {chosenPolicy && !chosenPolicy.ready && question === null && (
        <p class="warn small-text" data-testid="deploy-not-ready">
          Policy {chosenPolicy.id} is {notReadyText(chosenPolicy)}: deploying it asks you to confirm.
        </p>
      )}
      {question && chosenPolicy && (
        <div class="notice error deploy-confirm" role="alertdialog" aria-label="confirm the deploy" data-testid="deploy-confirm">
          <p>{question}</p>
          <div class="row buttons">
            <button
              type="button"
              class="primary"
              data-testid="deploy-confirm-button"
              disabled={busy || !robot.online || blocked !== null}
              onClick={() => {
                setConfirming(null);
                onDeploy(chosenPolicy.id, true);
              }}
            >
              Deploy anyway
            </button>
            <button type="button" class="small" data-testid="deploy-confirm-cancel" onClick={() => setConfirming(null)}>
              Cancel
            </button>
          </div>
        </div>
      )}
      <p class="small-text">
        Deployed: <span data-testid="deployed-policy">{robot.deployed_policy_id === null ? "none" : `policy ${robot.deployed_policy_id}`}</span>
        {deployedNotReady && (
          <span class="status-badge not-ready" data-testid="deployed-not-ready" title={deployedPolicy.readiness}>
            {deployedNotReady}
          </span>
        )}{" "}
        · <DeployStatus robot={robot} />
      </p>
      {policiesError && (
        <div class="notice error" role="alert">
          Could not load the policies: {policiesError}
        </div>
      )}
      {policies && offered.length === 0 && (
        <p class="muted small-text" data-testid="deploy-none">
          {tasks.length === 0
            ? "The robot has not said which tasks it runs yet: start its agent."
            : `No policy of task ${tasks.join(" or ")} in the registry: train one on the Train page.`}
        </p>
      )}
    </section>
  );
}

interface RunProps {
  robot: Robot;
  busy: boolean;
  onRun: (request: RunCreate) => void;
}

/** Run the deployed policy once, from one of the robot's starts. */
export function RobotRun({ robot, busy, onRun }: RunProps) {
  const starts = capabilitiesOf(robot).starts;
  const [start, setStart] = useState(() => defaultStart(starts));
  const [realtime, setRealtime] = useState(true);
  const [seconds, setSeconds] = useState("60");
  // A robot that connects after the page opened brings its starts with it.
  useEffect(() => {
    if (starts.length > 0 && !starts.includes(start)) setStart(defaultStart(starts));
  }, [starts.join(",")]);
  const maxSeconds = Number(seconds);
  const secondsOk = Number.isFinite(maxSeconds) && maxSeconds > 0 && maxSeconds <= MAX_RUN_SECONDS;
  // The role first: a viewer or operator is told that, not that the robot is busy.
  const blocked = useBlocked("admin");
  const why = blocked ? `running a policy ${blocked}` : whyCannotRun(robot);
  return (
    <section class="panel robot-run">
      <h3>Run</h3>
      <div class="row">
        <label>
          start
          <select data-testid="run-start" value={start} onChange={(e) => setStart(e.currentTarget.value)}>
            {(starts.length > 0 ? starts : [start]).map((s) => (
              <option key={s} value={s}>
                {s}
              </option>
            ))}
          </select>
        </label>
        <label>
          max seconds
          <input
            class="narrow"
            type="number"
            min={1}
            max={MAX_RUN_SECONDS}
            step={1}
            data-testid="run-max-seconds"
            value={seconds}
            onInput={(e) => setSeconds(e.currentTarget.value)}
          />
        </label>
        <label class="check" title="Off: the twin steps as fast as it can (a real robot always runs in real time)">
          <input type="checkbox" data-testid="run-realtime" checked={realtime} onChange={(e) => setRealtime(e.currentTarget.checked)} />
          realtime
        </label>
        <button
          type="button"
          class="primary"
          data-testid="run-button"
          disabled={busy || why !== null || !secondsOk}
          title={why ?? undefined}
          onClick={() => onRun({ start, realtime, max_seconds: maxSeconds })}
        >
          Run
        </button>
      </div>
      {!secondsOk && <p class="bad small-text">max seconds must be more than 0 and at most {MAX_RUN_SECONDS}</p>}
      {why && (
        <p class="muted small-text" data-testid="run-blocked">
          Cannot run: {why}.
        </p>
      )}
    </section>
  );
}
