import { useEffect, useState } from "preact/hooks";
import { createToken, listTokens, revokeApiToken } from "../api/access";
import { errorMessage } from "../api/client";
import type { ApiToken, ApiTokenCreate, ApiTokenCreated, Role } from "../api/types";
import { ROLES, ROLE_HELP } from "../auth/roles";
import { TOKEN_DEFAULT_DAYS, TOKEN_MAX_DAYS, tokenExample, tokenRequest, tokenState } from "../auth/tokens";
import { shortDate } from "./format";

const COLUMNS = ["name", "role", "starts with", "made by", "made", "expires", "last used", "state", ""];

/** API tokens for scripts and CI: list, make (shown once), revoke. */
export function AccessTokens() {
  const [tokens, setTokens] = useState<ApiToken[] | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [created, setCreated] = useState<ApiTokenCreated | null>(null);
  const [busy, setBusy] = useState(false);
  const [now, setNow] = useState(() => Date.now());

  const load = async () => {
    try {
      setTokens((await listTokens()).items);
      setNow(Date.now());
    } catch (e) {
      setError(`Could not load the tokens: ${errorMessage(e)}`);
    }
  };
  useEffect(() => void load(), []);

  const act = async (action: () => Promise<void>) => {
    setBusy(true);
    setError(null);
    try {
      await action();
    } catch (e) {
      setError(errorMessage(e));
    } finally {
      setBusy(false);
      await load();
    }
  };
  const revoke = (token: ApiToken) => {
    if (!window.confirm(`Revoke the token ${token.name}? Scripts using it are refused from their next request.`)) return;
    void act(async () => {
      await revokeApiToken(token.id);
      if (created?.id === token.id) setCreated(null);
    });
  };

  return (
    <section class="panel access-tokens" data-testid="access-tokens">
      <h3>API tokens</h3>
      <p class="muted small-text">
        For scripts and CI: send <code>Authorization: Bearer &lt;token&gt;</code>. A token acts with its role until it
        expires or is revoked. From a shell: <code>dolly tokens create --name ci --role operator</code>.
      </p>
      <TokenCreateForm busy={busy} onCreate={(body) => void act(async () => setCreated(await createToken(body)))} />
      {created && <NewToken created={created} onDismiss={() => setCreated(null)} />}
      {error && (
        <div class="notice error" role="alert" data-testid="tokens-error">
          {error}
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
            {(tokens ?? []).map((token) => {
              const state = tokenState(token, now);
              return (
                <tr key={token.id} data-testid="token-row" data-token-id={token.id} data-token-name={token.name}>
                  <td>
                    <strong>{token.name}</strong> <span class="muted">#{token.id}</span>
                  </td>
                  <td>{token.role}</td>
                  <td>
                    <code>{token.prefix}…</code>
                  </td>
                  <td>{token.created_by}</td>
                  <td class="nowrap">{shortDate(token.created_at)}</td>
                  <td class="nowrap">{token.expires_at ? shortDate(token.expires_at) : "never"}</td>
                  <td class="nowrap">{token.last_used_at ? shortDate(token.last_used_at) : <span class="muted">never</span>}</td>
                  <td data-testid="token-state" data-state={state} class={state === "active" ? "ok" : "bad"}>
                    {state}
                  </td>
                  <td class="actions">
                    <button
                      type="button"
                      class="small danger"
                      data-testid="token-revoke"
                      disabled={busy || state !== "active"}
                      title={state === "active" ? "Refuse this token from now on" : `the token is ${state}`}
                      onClick={() => revoke(token)}
                    >
                      Revoke
                    </button>
                  </td>
                </tr>
              );
            })}
          </tbody>
        </table>
      </div>
      {tokens && tokens.length === 0 && (
        <div class="empty" data-testid="tokens-empty">
          No API tokens yet.
        </div>
      )}
    </section>
  );
}

function TokenCreateForm({ busy, onCreate }: { busy: boolean; onCreate: (body: ApiTokenCreate) => void }) {
  const [name, setName] = useState("");
  const [role, setRole] = useState<Role>("operator");
  const [days, setDays] = useState(String(TOKEN_DEFAULT_DAYS));
  const request = tokenRequest(name, role, days);
  const submit = (event: Event) => {
    event.preventDefault();
    if (!request.ok) return;
    onCreate(request.body);
    setName("");
  };
  return (
    <form class="row" onSubmit={submit}>
      <label>
        name
        <input data-testid="token-name" value={name} maxLength={64} placeholder="ci" onInput={(e) => setName(e.currentTarget.value)} />
      </label>
      <label title={ROLE_HELP[role]}>
        role
        <select data-testid="token-role" value={role} onChange={(e) => setRole(e.currentTarget.value as Role)}>
          {ROLES.map((r) => (
            <option key={r} value={r}>
              {r}
            </option>
          ))}
        </select>
      </label>
      <label>
        expires in days
        <input
          class="narrow"
          type="number"
          min={1}
          max={TOKEN_MAX_DAYS}
          data-testid="token-expires"
          value={days}
          onInput={(e) => setDays(e.currentTarget.value)}
        />
      </label>
      <button type="submit" class="primary" data-testid="token-create" disabled={busy || !request.ok} title={request.ok ? undefined : request.error}>
        Create token
      </button>
    </form>
  );
}

/** The new token, shown the one time the server answers it. */
function NewToken({ created, onDismiss }: { created: ApiTokenCreated; onDismiss: () => void }) {
  const [copied, setCopied] = useState<string | null>(null);
  const copy = async () => {
    try {
      await navigator.clipboard.writeText(created.token);
      setCopied("Copied.");
    } catch (e) {
      // A plain-http studio on another host has no clipboard API: select it for Ctrl-C instead.
      const code = document.querySelector<HTMLElement>('[data-testid="api-token"]');
      if (code) window.getSelection()?.selectAllChildren(code);
      setCopied(`The browser refused the clipboard (${errorMessage(e)}): the token is selected, press Ctrl-C.`);
    }
  };
  return (
    <div class="token-reveal" role="status" data-testid="token-reveal" data-token-id={created.id}>
      <p>
        <strong>Copy this token now: it is shown only this once.</strong> Anyone who holds it acts as{" "}
        <strong>{created.role}</strong> until {created.expires_at ? shortDate(created.expires_at) : "it is revoked"}: keep it
        out of code and logs, in a secret store.
      </p>
      <code class="token" data-testid="api-token">
        {created.token}
      </code>
      <pre class="command">{tokenExample(created.token, location.origin)}</pre>
      <div class="row">
        <button type="button" class="small" data-testid="token-copy" onClick={() => void copy()}>
          Copy token
        </button>
        <button type="button" class="small" data-testid="token-dismiss" onClick={onDismiss}>
          I stored it: hide
        </button>
        {copied && (
          <span class="muted" data-testid="token-copied">
            {copied}
          </span>
        )}
      </div>
    </div>
  );
}
