import { useState } from "preact/hooks";
import { errorMessage } from "../api/client";
import type { Me } from "../api/types";
import { roleAllows, signedInAs } from "../auth/roles";
import { signOutHere } from "../auth/session";
import { NAV_ROUTES, ROUTE_LABELS, type Route, routeHref, signInHref } from "../router";
import { useTeleop } from "../teleop/useTeleop";

export function Nav({ route, me }: { route: Route; me: Me }) {
  const { telemetry, connection } = useTeleop();
  const [signOutError, setSignOutError] = useState<string | null>(null);
  // Recording keeps going on other pages; say so in the nav so it is never forgotten.
  const state = connection.kind === "connected" ? telemetry?.recording.state : undefined;
  // Access (tokens, users) is for admins: the others do not see the tab at all.
  const routes = NAV_ROUTES.filter((r) => r !== "access" || roleAllows(me.role, "admin"));
  const signOut = async () => {
    setSignOutError(null);
    try {
      await signOutHere();
      location.hash = signInHref(route);
    } catch (e) {
      setSignOutError(`Could not sign out: ${errorMessage(e)}`);
    }
  };
  return (
    <header class="nav">
      <span class="brand">Dolly Studio</span>
      <nav>
        {routes.map((r) => (
          <a
            key={r}
            href={routeHref(r)}
            class={r === route ? "active" : ""}
            aria-current={r === route ? "page" : undefined}
            data-testid={`nav-${r}`}
          >
            {ROUTE_LABELS[r]}
          </a>
        ))}
      </nav>
      {(state === "recording" || state === "paused") && (
        <a class={`nav-rec ${state}`} href={routeHref("capture")} data-testid="nav-recording">
          ● {state === "paused" ? "PAUSED" : "REC"}
        </a>
      )}
      <div class="nav-user">
        <a
          href={routeHref("account")}
          class={`nav-account ${route === "account" ? "active" : ""}`}
          data-testid="nav-user"
          title="Your account: who you are signed in as, your password"
        >
          {signedInAs(me)}
        </a>
        <span class={`role-badge role-${me.role}`} data-testid="nav-role">
          {me.role}
        </span>
        {/* Only a session can sign out; a token or the local user of a script has none. */}
        {me.via === "session" && (
          <button type="button" class="small" data-testid="sign-out" onClick={() => void signOut()}>
            Sign out
          </button>
        )}
        {signOutError && (
          <span class="bad small-text" role="alert">
            {signOutError}
          </span>
        )}
      </div>
    </header>
  );
}
