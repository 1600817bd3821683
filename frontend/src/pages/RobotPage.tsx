import { useEffect, useRef, useState } from "preact/hooks";
import { ApiError, errorMessage } from "../api/client";
import { deleteRobot, deployPolicy, listRobots, revokeToken, rotateToken, startRun } from "../api/robots";
import { listPolicies } from "../api/training";
import type { Policy, Robot, RobotCreated, RunCreate } from "../api/types";
import { EStopButton } from "../components/EStopButton";
import { FramingErrorPlot } from "../components/FramingErrorPlot";
import { LiveCamera } from "../components/LiveCamera";
import { LiveRunPanel } from "../components/LiveRunPanel";
import { RobotDeploy, RobotRun } from "../components/RobotCommands";
import { RobotRegister, TokenReveal } from "../components/RobotRegister";
import { RobotTable } from "../components/RobotTable";
import { Sim2RealCampaign } from "../components/Sim2RealCampaign";
import { Sim2RealReport } from "../components/Sim2RealReport";
import { usePolling } from "../components/usePolling";
import { withLiveStatus } from "../robot/robots";
import { useRobotLive } from "../robot/useRobotLive";
import { useRobotTakeover } from "../robot/useRobotTakeover";
import { useExpertFigures } from "../training/useExpertFigures";

const POLL_MS = 2000;
/** The registry's newest policies (GET /api/policies answers at most 500). */
const POLICY_LIMIT = 500;

export function RobotPage() {
  const [robots, setRobots] = useState<Robot[] | null>(null);
  const [loadError, setLoadError] = useState<ApiError | null>(null);
  const [now, setNow] = useState(() => Date.now());
  const [selectedId, setSelectedId] = useState<number | null>(null);
  const [token, setToken] = useState<RobotCreated | null>(null);
  const [actionError, setActionError] = useState<string | null>(null);
  const [notice, setNotice] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);
  const [policies, setPolicies] = useState<Policy[] | null>(null);
  const [policiesError, setPoliciesError] = useState<string | null>(null);
  const [reportKey, setReportKey] = useState(0);
  const justCreated = useRef<number | null>(null);

  const loadRobots = async () => {
    try {
      const list = await listRobots();
      setRobots(list.items);
      setNow(Date.now());
      setLoadError(null);
      // Keep the selection while its robot exists (or was just made: a poll that began before
      // it was answers without it); else show the first robot.
      setSelectedId((id) =>
        id !== null && (id === justCreated.current || list.items.some((r) => r.id === id)) ? id : (list.items[0]?.id ?? null),
      );
    } catch (e) {
      setLoadError(e instanceof ApiError ? e : new ApiError(errorMessage(e), 0));
    }
  };

  const loadPolicies = async () => {
    try {
      setPolicies((await listPolicies({ limit: POLICY_LIMIT })).items);
      setPoliciesError(null);
    } catch (e) {
      setPoliciesError(errorMessage(e));
    }
  };

  useEffect(() => {
    void loadRobots();
    void loadPolicies();
  }, []);
  usePolling(loadRobots, POLL_MS, true);

  const { live, state } = useRobotLive(selectedId);
  const experts = useExpertFigures();
  const listed = robots?.find((r) => r.id === selectedId) ?? null;
  // The feed's status only while it is connected: a lost feed's last word goes stale.
  const liveStatus = state?.connection.kind === "connected" ? state.view.status : null;
  const selected = listed && withLiveStatus(listed, liveStatus);
  // Taking over needs a run running on the robot shown: the pad is read and sent only then.
  const running = state !== null && live !== null && live.robotId === selectedId && state.view.runStatus === "running";
  const takeover = useRobotTakeover(selectedId, running);

  // A run that ends adds to the report and frees the robot: fetch both again.
  const finished = state?.view.lastFinishedRunId ?? null;
  useEffect(() => {
    if (finished === null) return;
    setReportKey((n) => n + 1);
    void loadRobots();
  }, [finished]);

  /** Do one thing the operator asked for, showing the server's reason when it refuses. */
  const act = async (what: string, action: () => Promise<void>) => {
    setBusy(true);
    setActionError(null);
    setNotice(null);
    try {
      await action();
    } catch (e) {
      setActionError(`${what}: ${errorMessage(e)}`);
    } finally {
      setBusy(false);
      await loadRobots();
    }
  };

  const created = (robot: RobotCreated) => {
    setToken(robot);
    justCreated.current = robot.id;
    setSelectedId(robot.id);
    void loadRobots();
  };
  const rotate = (robot: Robot) =>
    act(`Could not rotate the token of ${robot.name}`, async () => {
      setToken(await rotateToken(robot.id));
      setNotice(`${robot.name} has a new token: its agent was disconnected; restart it with the new token.`);
    });
  const revoke = (robot: Robot) => {
    if (!window.confirm(`Revoke the token of ${robot.name}? Its agent is disconnected until the token is rotated.`)) return;
    void act(`Could not revoke the token of ${robot.name}`, async () => {
      await revokeToken(robot.id);
      setNotice(`The token of ${robot.name} is revoked.`);
    });
  };
  const remove = (robot: Robot) => {
    if (!window.confirm(`Delete ${robot.name} with all its runs? This cannot be undone.`)) return;
    void act(`Could not delete ${robot.name}`, async () => {
      await deleteRobot(robot.id);
      if (token?.id === robot.id) setToken(null);
      if (justCreated.current === robot.id) justCreated.current = null;
      setSelectedId((id) => (id === robot.id ? null : id));
      setNotice(`Deleted ${robot.name}.`);
    });
  };
  const deploy = (robot: Robot, policyId: number, force: boolean) =>
    act(`Could not deploy policy ${policyId} on ${robot.name}`, async () => {
      const answer = await deployPolicy(robot.id, policyId, force);
      setRobots((list) => list && list.map((r) => (r.id === answer.id ? answer : r)));
      const anyway = force ? " (not ready: deployed anyway, as confirmed)" : "";
      setNotice(`Deploying policy ${policyId} on ${robot.name}${anyway}: waiting for the robot to answer…`);
    });
  const run = (robot: Robot, request: RunCreate) =>
    act(`Could not start a run on ${robot.name}`, async () => {
      const answer = await startRun(robot.id, request);
      setNotice(`Run ${answer.id} of policy ${answer.policy_id} from ${answer.start} on ${robot.name}.`);
    });

  const items = robots ?? [];
  return (
    <div class="robot-page">
      <EStopButton selected={selected} robots={items} />
      {loadError && (
        <div class="banner banner-unreachable" role="alert" data-testid="robots-load-error">
          {loadError.unreachable ? "Server unreachable: the robots could not be loaded." : `Could not load the robots: ${loadError.message}`}{" "}
          <button type="button" class="small" onClick={() => void loadRobots()}>
            Retry
          </button>
        </div>
      )}
      <div class="robot-top">
        <section class="panel robots-panel">
          <h3>Robots</h3>
          <RobotTable
            robots={items}
            selectedId={selectedId}
            now={now}
            busy={busy}
            onSelect={(r) => setSelectedId(r.id)}
            onRotate={(r) => void rotate(r)}
            onRevoke={revoke}
            onDelete={remove}
          />
          {robots && items.length === 0 && !loadError && (
            <div class="empty" data-testid="robots-empty">
              No robots yet: register one, then start its agent with the command shown.
            </div>
          )}
        </section>
        <section class="panel register-panel">
          <h3>Register a robot</h3>
          <RobotRegister onCreated={created} />
          {token && <TokenReveal created={token} onDismiss={() => setToken(null)} />}
        </section>
      </div>
      {actionError && (
        <div class="notice error" role="alert" data-testid="robot-error">
          {actionError}
        </div>
      )}
      {notice && (
        <div class="notice ok" role="status" data-testid="robot-notice">
          {notice}
        </div>
      )}
      {/* The session follows the selection one render late: never show another robot's feed. */}
      {selected && live && state && live.robotId === selected.id && (
        <div class="robot-selected" data-testid="robot-selected" data-robot-id={selected.id}>
          <h2>
            {selected.name} <span class="muted">#{selected.id} · {selected.backend}</span>
          </h2>
          <div class="robot-controls">
            <RobotDeploy
              key={`deploy-${selected.id}`}
              robot={selected}
              policies={policies}
              policiesError={policiesError}
              busy={busy}
              onDeploy={(id, force) => void deploy(selected, id, force)}
              onReloadPolicies={() => void loadPolicies()}
            />
            <RobotRun key={`run-${selected.id}`} robot={selected} busy={busy} onRun={(r) => void run(selected, r)} />
            <Sim2RealCampaign key={`campaign-${selected.id}`} robot={selected} onFinished={() => setReportKey((n) => n + 1)} />
          </div>
          <div class="robot-live" key={`live-${selected.id}`}>
            <div class="live-main">
              <div class="live-cameras">
                <LiveCamera live={live} camera="sim" />
                <LiveCamera live={live} camera="real" />
              </div>
              <FramingErrorPlot series={live.series} />
            </div>
            <LiveRunPanel
              connection={state.connection}
              view={state.view}
              expert={experts.get(policies?.find((p) => p.id === selected.deployed_policy_id)?.task ?? "")}
              takeover={takeover}
            />
          </div>
        </div>
      )}
      <Sim2RealReport policies={policies} suggested={selected?.deployed_policy_id ?? null} reloadKey={reportKey} />
    </div>
  );
}
