import { useState } from "preact/hooks";
import { ApiError, errorMessage } from "../api/client";
import type { Me } from "../api/types";
import { signedInAs } from "../auth/roles";
import { type Mode, signInWithPassword } from "../auth/session";
import { afterSignIn, routeHref, routeQuery } from "../router";

interface Props {
  mode: Mode;
  /** This browser's session went away (signed out elsewhere, expired, the user disabled). */
  ended: boolean;
  /** Someone is signed in already (the sign-in page was asked for by its address). */
  me: Me | null;
  hash: string;
}

/**
 * The sign-in page: a name and password in every mode; in the loopback single-user mode,
 * first the one-time link that `dolly up` prints (or `dolly login-link` makes). Shown in
 * place of any page while nobody is signed in; signing in shows the page asked for.
 */
export function SignInPage({ mode, ended, me, hash }: Props) {
  const [name, setName] = useState("");
  const [password, setPassword] = useState("");
  const [busy, setBusy] = useState(false);
  const [error, setError] = useState<string | null>(null);
  const linkInvalid = routeQuery(hash).get("link") === "invalid";
  const local = mode === "local";

  const submit = async (event: Event) => {
    event.preventDefault();
    setBusy(true);
    setError(null);
    try {
      await signInWithPassword(name.trim(), password);
      const next = afterSignIn(location.hash);
      if (next !== null) location.hash = next;
    } catch (e) {
      // 401: the server's own words ("wrong name or password"); else why it did not answer.
      setError(e instanceof ApiError && e.status === 401 ? e.message : `Could not sign in: ${errorMessage(e)}`);
      setPassword("");
    } finally {
      setBusy(false);
    }
  };

  return (
    <div class="signin" data-testid="signin-page" data-mode={mode}>
      <h2>Sign in to Dolly Studio</h2>
      {linkInvalid && (
        <div class="notice error" role="alert" data-testid="signin-link-invalid">
          That sign-in link does not work: it was used already, it expired (links last 15 minutes), or it is not this
          studio's. Run <code>dolly login-link</code> on the studio's machine for a new one.
        </div>
      )}
      {ended && !linkInvalid && (
        <div class="notice error" role="alert" data-testid="signin-ended">
          You were signed out (the session ended, expired, or was signed out elsewhere): sign in again.
        </div>
      )}
      {me && (
        <div class="notice ok" role="status" data-testid="signin-already">
          This browser is signed in as {signedInAs(me)} ({me.role}). <a href={afterSignIn(hash) ?? routeHref("capture")}>Go to the studio</a>
        </div>
      )}
      {local && (
        <section class="panel signin-link" data-testid="signin-link-help">
          <h3>On this machine</h3>
          <p>
            Open the link that <code>dolly up</code> printed when it started (&ldquo;Open this link to sign the browser
            in&rdquo;), or run <code>dolly login-link</code> for a new one. A link signs in one browser, once, within 15
            minutes.
          </p>
          <p class="muted small-text">
            Scripts on this machine need no sign-in; web pages of other sites can neither use the studio nor drive the
            robot.
          </p>
        </section>
      )}
      <form class="panel signin-form" onSubmit={(e) => void submit(e)}>
        <h3>{local ? "Or with a name and password" : "Name and password"}</h3>
        <label>
          name
          <input data-testid="signin-name" autocomplete="username" value={name} maxLength={64} onInput={(e) => setName(e.currentTarget.value)} />
        </label>
        <label>
          password
          <input
            data-testid="signin-password"
            type="password"
            autocomplete="current-password"
            value={password}
            onInput={(e) => setPassword(e.currentTarget.value)}
          />
        </label>
        <button type="submit" class="primary" data-testid="signin-submit" disabled={busy || name.trim() === "" || password === ""}>
          Sign in
        </button>
        {error && (
          <div class="notice error" role="alert" data-testid="signin-error">
            {error}
          </div>
        )}
        {!local && (
          <p class="muted small-text">
            No account? An admin makes one on the Access page, or with <code>dolly users create NAME --role viewer</code>.
          </p>
        )}
      </form>
    </div>
  );
}
