import type { Robot } from "../api/types";
import { heardAgo } from "../robot/robots";
import { useBlocked } from "../auth/useAuth";

const COLUMNS = ["", "name", "backend", "policy", "deploy", "last heartbeat", "run", "token", ""];

interface Props {
  robots: readonly Robot[];
  selectedId: number | null;
  now: number;
  busy: boolean;
  onSelect: (robot: Robot) => void;
  onRotate: (robot: Robot) => void;
  onRevoke: (robot: Robot) => void;
  onDelete: (robot: Robot) => void;
}

/** The deploy status, with the agent's reason for a refusal or an error. */
export function DeployStatus({ robot }: { robot: Pick<Robot, "deploy_status" | "deploy_reason" | "deployed_policy_id"> }) {
  const status = robot.deploy_status;
  return (
    <span class={`deploy-status deploy-${status}`} data-testid="deploy-status" data-status={status}>
      {status}
      {robot.deploy_reason && <span class="deploy-reason">: {robot.deploy_reason}</span>}
    </span>
  );
}

export function RobotTable({ robots, selectedId, now, busy, onSelect, onRotate, onRevoke, onDelete }: Props) {
  // Tokens and deleting are for admins: the others see the buttons disabled, and why.
  const blocked = useBlocked("admin");
  const title = (action: string, text: string) => (blocked ? `${action} ${blocked}` : text);
  // The row selects; its buttons must not.
  const act = (event: Event, action: () => void) => {
    event.stopPropagation();
    action();
  };
  return (
    <div class="table-wrap">
      <table class="demos robots-table">
        <thead>
          <tr>
            {COLUMNS.map((c, i) => (
              <th key={i}>{c}</th>
            ))}
          </tr>
        </thead>
        <tbody>
          {robots.map((robot) => (
            <tr
              key={robot.id}
              class={robot.id === selectedId ? "active" : ""}
              data-testid="robot-row"
              data-robot-id={robot.id}
              aria-selected={robot.id === selectedId}
              onClick={() => onSelect(robot)}
            >
              <td>
                <span
                  class={`online-dot ${robot.online ? "on" : "off"}`}
                  data-testid="robot-online"
                  data-online={String(robot.online)}
                  title={robot.online ? "online: its agent is connected" : "offline"}
                  aria-label={robot.online ? "online" : "offline"}
                />
              </td>
              <td>
                <strong>{robot.name}</strong> <span class="muted">#{robot.id}</span>
              </td>
              <td>{robot.backend}</td>
              <td data-testid="robot-policy">{robot.deployed_policy_id ?? "—"}</td>
              <td>
                <DeployStatus robot={robot} />
              </td>
              <td class="nowrap" title={robot.last_heartbeat_at ?? "never heard from"}>
                {heardAgo(robot.last_heartbeat_at, now)}
              </td>
              <td>{robot.campaign_running ? "campaign" : (robot.run_id ?? "—")}</td>
              <td>{robot.token_revoked ? <span class="bad">revoked</span> : <span class="muted">active</span>}</td>
              <td class="actions">
                <button
                  type="button"
                  class="small"
                  data-testid="robot-rotate"
                  disabled={busy || blocked !== null}
                  title={title("Rotating the token", "A new token, shown once; the old one stops working and the agent disconnects")}
                  onClick={(e) => act(e, () => onRotate(robot))}
                >
                  Rotate token
                </button>
                <button
                  type="button"
                  class="small danger"
                  data-testid="robot-revoke"
                  disabled={busy || robot.token_revoked || blocked !== null}
                  title={title("Revoking the token", "Refuse the token from now on (rotate to let the robot back)")}
                  onClick={(e) => act(e, () => onRevoke(robot))}
                >
                  Revoke
                </button>
                <button
                  type="button"
                  class="small danger"
                  data-testid="robot-delete"
                  disabled={busy || blocked !== null}
                  title={title("Deleting a robot", "Delete the robot with its runs")}
                  onClick={(e) => act(e, () => onDelete(robot))}
                >
                  Delete
                </button>
              </td>
            </tr>
          ))}
        </tbody>
      </table>
    </div>
  );
}
