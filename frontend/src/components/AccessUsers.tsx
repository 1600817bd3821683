import { useEffect, useState } from "preact/hooks";
import { createUser, deleteUser, listUsers, updateUser } from "../api/access";
import { errorMessage } from "../api/client";
import type { Me, Role, User, UserUpdate } from "../api/types";
import { ROLES, ROLE_HELP } from "../auth/roles";
import { passwordProblem } from "../auth/tokens";
import { shortDate } from "./format";

const COLUMNS = ["name", "role", "disabled", "made", ""];

/** The studio's users: list, make, change a role, disable, delete. */
export function AccessUsers({ me }: { me: Me }) {
  const [users, setUsers] = useState<User[] | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [notice, setNotice] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);

  const load = async () => {
    try {
      setUsers((await listUsers()).items);
    } catch (e) {
      setError(`Could not load the users: ${errorMessage(e)}`);
    }
  };
  useEffect(() => void load(), []);

  const act = async (what: string, action: () => Promise<void>) => {
    setBusy(true);
    setError(null);
    setNotice(null);
    try {
      await action();
    } catch (e) {
      setError(`${what}: ${errorMessage(e)}`);
    } finally {
      setBusy(false);
      await load();
    }
  };
  const change = (user: User, changes: Pick<UserUpdate, "role" | "disabled">, done: string) => {
    // Shown at once (a checkbox that springs back until the answer reads as refused); the
    // list is fetched again afterwards, so a refusal puts it back.
    setUsers((list) => list && list.map((u) => (u.id === user.id ? { ...u, ...changes } : u)));
    void act(`Could not change ${user.name}`, async () => {
      await updateUser(user.id, changes);
      setNotice(done);
    });
  };
  const remove = (user: User) => {
    if (!window.confirm(`Delete the user ${user.name}? They are signed out everywhere.`)) return;
    void act(`Could not delete ${user.name}`, async () => {
      await deleteUser(user.id);
      setNotice(`Deleted ${user.name}.`);
    });
  };

  return (
    <section class="panel access-users" data-testid="access-users">
      <h3>Users</h3>
      <p class="muted small-text">
        {ROLES.map((r) => (
          <span key={r}>
            <strong>{r}</strong>: {ROLE_HELP[r]}.{" "}
          </span>
        ))}
        Disabling a user signs them out everywhere.
      </p>
      <UserCreateForm
        busy={busy}
        onCreate={(name, password, role) =>
          void act(`Could not create ${name}`, async () => {
            await createUser({ name, password, role });
            setNotice(`Created ${name} (${role}).`);
          })
        }
      />
      {error && (
        <div class="notice error" role="alert" data-testid="users-error">
          {error}
        </div>
      )}
      {notice && (
        <div class="notice ok" role="status" data-testid="users-notice">
          {notice}
        </div>
      )}
      <div class="table-wrap">
        <table class="demos access-table">
          <thead>
            <tr>
              {COLUMNS.map((c, i) => (
                <th key={i}>{c}</th>
              ))}
            </tr>
          </thead>
          <tbody>
            {(users ?? []).map((user) => {
              const you = me.via === "session" && user.name === me.name;
              return (
                <tr key={user.id} data-testid="user-row" data-user-id={user.id} data-user-name={user.name}>
                  <td>
                    <strong>{user.name}</strong> {you && <span class="muted">(you)</span>}
                  </td>
                  <td>
                    <select
                      data-testid="user-role"
                      aria-label={`role of ${user.name}`}
                      value={user.role}
                      disabled={busy || you}
                      title={you ? "another admin changes your role" : ROLE_HELP[user.role]}
                      onChange={(e) => {
                        const role = e.currentTarget.value as Role;
                        change(user, { role }, `${user.name} is ${role} now.`);
                      }}
                    >
                      {ROLES.map((r) => (
                        <option key={r} value={r}>
                          {r}
                        </option>
                      ))}
                    </select>
                  </td>
                  <td>
                    <input
                      type="checkbox"
                      data-testid="user-disabled"
                      aria-label={`${user.name} disabled`}
                      checked={user.disabled}
                      disabled={busy || you}
                      title={you ? "you cannot disable yourself here" : "a disabled user cannot sign in"}
                      onChange={(e) => {
                        const disabled = e.currentTarget.checked;
                        change(user, { disabled }, disabled ? `${user.name} is disabled and signed out.` : `${user.name} can sign in again.`);
                      }}
                    />
                  </td>
                  <td class="nowrap">{shortDate(user.created_at)}</td>
                  <td class="actions">
                    <button
                      type="button"
                      class="small danger"
                      data-testid="user-delete"
                      disabled={busy || you}
                      title={you ? "you cannot delete yourself here" : "Delete the user and their sessions"}
                      onClick={() => remove(user)}
                    >
                      Delete
                    </button>
                  </td>
                </tr>
              );
            })}
          </tbody>
        </table>
      </div>
      {users && users.length === 0 && (
        <div class="empty" data-testid="users-empty">
          No users yet: this studio runs in the single-user mode on this machine. Users sign in with a name and password.
        </div>
      )}
    </section>
  );
}

function UserCreateForm({ busy, onCreate }: { busy: boolean; onCreate: (name: string, password: string, role: Role) => void }) {
  const [name, setName] = useState("");
  const [password, setPassword] = useState("");
  const [role, setRole] = useState<Role>("viewer");
  const problem = password === "" ? null : passwordProblem(password);
  const ready = name.trim() !== "" && password !== "" && problem === null;
  const submit = (event: Event) => {
    event.preventDefault();
    if (!ready) return;
    onCreate(name.trim(), password, role);
    setName("");
    setPassword("");
  };
  return (
    <form class="row" onSubmit={submit}>
      <label>
        name
        <input data-testid="user-name" value={name} maxLength={64} autocomplete="off" onInput={(e) => setName(e.currentTarget.value)} />
      </label>
      <label>
        password
        <input
          data-testid="user-password"
          type="password"
          autocomplete="new-password"
          value={password}
          onInput={(e) => setPassword(e.currentTarget.value)}
        />
      </label>
      <label title={ROLE_HELP[role]}>
        role
        <select data-testid="user-new-role" value={role} onChange={(e) => setRole(e.currentTarget.value as Role)}>
          {ROLES.map((r) => (
            <option key={r} value={r}>
              {r}
            </option>
          ))}
        </select>
      </label>
      <button type="submit" class="primary" data-testid="user-create" disabled={busy || !ready}>
        Create user
      </button>
      {problem && <span class="bad small-text">{problem}</span>}
    </form>
  );
}
