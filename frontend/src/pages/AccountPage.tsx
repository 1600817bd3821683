import { useState } from "preact/hooks";
import { changePassword } from "../api/access";
import { errorMessage } from "../api/client";
import type { Me } from "../api/types";
import { ROLE_HELP, signedInAs } from "../auth/roles";
import { passwordProblem } from "../auth/tokens";

const VIA: Record<NonNullable<Me["via"]>, string> = {
  session: "this browser's session",
  token: "an API token",
  local: "being on this machine",
};

/** Who is signed in, with what role, and (a user with a password) changing it. */
export function AccountPage({ me }: { me: Me }) {
  // The local user of the single-user mode has no password: it signs in with a link.
  const hasPassword = me.via === "session" && me.name !== "local";
  return (
    <div class="account">
      <section class="panel" data-testid="account">
        <h3>Your account</h3>
        <p>
          Signed in as <strong>{signedInAs(me)}</strong>, role <strong>{me.role}</strong>
          {me.role && <span class="muted"> ({ROLE_HELP[me.role]})</span>}, by {me.via ? VIA[me.via] : "?"}.
        </p>
        {!hasPassword && (
          <p class="muted small-text">
            The local user has no password: a browser signs in with the link <code>dolly up</code> printed, or one from{" "}
            <code>dolly login-link</code>.
          </p>
        )}
      </section>
      {hasPassword && <OwnPassword />}
    </div>
  );
}

function OwnPassword() {
  const [current, setCurrent] = useState("");
  const [next, setNext] = useState("");
  const [outcome, setOutcome] = useState<{ ok: boolean; text: string } | null>(null);
  const [busy, setBusy] = useState(false);
  const problem = next === "" ? null : passwordProblem(next);
  const submit = async (event: Event) => {
    event.preventDefault();
    setBusy(true);
    setOutcome(null);
    try {
      await changePassword(current, next);
      setOutcome({ ok: true, text: "Password changed: your other sessions are signed out." });
      setCurrent("");
      setNext("");
    } catch (e) {
      setOutcome({ ok: false, text: `Could not change the password: ${errorMessage(e)}` });
    } finally {
      setBusy(false);
    }
  };
  return (
    <section class="panel access-password">
      <h3>Your password</h3>
      <form class="row" onSubmit={(e) => void submit(e)}>
        <label>
          current password
          <input type="password" autocomplete="current-password" data-testid="password-current" value={current} onInput={(e) => setCurrent(e.currentTarget.value)} />
        </label>
        <label>
          new password
          <input type="password" autocomplete="new-password" data-testid="password-new" value={next} onInput={(e) => setNext(e.currentTarget.value)} />
        </label>
        <button type="submit" data-testid="password-change" disabled={busy || current === "" || next === "" || problem !== null}>
          Change password
        </button>
        {problem && <span class="bad small-text">{problem}</span>}
      </form>
      {outcome && (
        <div
          class={`notice ${outcome.ok ? "ok" : "error"}`}
          role={outcome.ok ? "status" : "alert"}
          data-testid={outcome.ok ? "password-changed" : "password-error"}
        >
          {outcome.text}
        </div>
      )}
    </section>
  );
}
