import { useEffect, useState } from "preact/hooks";
import { FirstRunGuide } from "./components/FirstRunGuide";
import { Nav } from "./components/Nav";
import { auth } from "./auth/session";
import { useAuth } from "./auth/useAuth";
import { AccessPage } from "./pages/AccessPage";
import { AccountPage } from "./pages/AccountPage";
import { CapturePage } from "./pages/CapturePage";
import { LibraryPage } from "./pages/LibraryPage";
import { PoliciesPage } from "./pages/PoliciesPage";
import { RobotPage } from "./pages/RobotPage";
import { SignInPage } from "./pages/SignInPage";
import { TrainPage } from "./pages/TrainPage";
import { ViewerPage } from "./pages/ViewerPage";
import { type Route, parseRoute } from "./router";
import { teleop } from "./teleop/client";

/** The pages of the path from a take to a deployed policy: the first-run guide heads them. */
const GUIDED: readonly Route[] = ["capture", "library", "train", "policies", "robot"];

export function App() {
  const [hash, setHash] = useState(() => location.hash);
  useEffect(() => {
    const onHash = () => setHash(location.hash);
    window.addEventListener("hashchange", onHash);
    return () => window.removeEventListener("hashchange", onHash);
  }, []);
  const state = useAuth();
  useEffect(() => void auth.refresh(), []);
  // A browser signed out must not keep a teleop session open: the socket goes with it
  // (the Capture page connects again once someone signs in).
  const signedOut = state.kind === "signed_out";
  useEffect(() => {
    if (signedOut) teleop.stop();
  }, [signedOut]);

  const route = parseRoute(hash);
  if (state.kind === "checking" || state.kind === "unreachable") {
    return (
      <div class="app">
        <header class="nav">
          <span class="brand">Dolly Studio</span>
        </header>
        <main class="page">
          {state.kind === "checking" ? (
            <p class="muted" data-testid="auth-checking">
              Checking who is signed in…
            </p>
          ) : (
            <div class="banner banner-unreachable" role="alert" data-testid="auth-unreachable">
              Cannot tell who is signed in: {state.reason}. Retrying…{" "}
              <button type="button" class="small" onClick={() => void auth.refresh()}>
                Retry now
              </button>
            </div>
          )}
        </main>
      </div>
    );
  }
  if (state.kind === "signed_out" || route === "signin") {
    // Nobody signed in: the sign-in page stands in for the page asked for (the address
    // stays, so signing in shows that page).
    const me = state.kind === "signed_in" ? state.me : null;
    return (
      <div class="app">
        <header class="nav">
          <span class="brand">Dolly Studio</span>
        </header>
        <main class="page page-signin">
          <SignInPage
            mode={state.kind === "signed_in" ? state.me.mode : state.mode}
            ended={state.kind === "signed_out" && state.ended}
            me={me}
            hash={hash}
          />
        </main>
      </div>
    );
  }
  return (
    <div class="app">
      <Nav route={route} me={state.me} />
      <main class={`page page-${route}`}>
        {GUIDED.includes(route) && <FirstRunGuide route={route} />}
        {route === "capture" && <CapturePage />}
        {route === "library" && <LibraryPage />}
        {route === "train" && <TrainPage />}
        {route === "policies" && <PoliciesPage />}
        {route === "robot" && <RobotPage />}
        {route === "3d" && <ViewerPage />}
        {route === "access" && <AccessPage me={state.me} />}
        {route === "account" && <AccountPage me={state.me} />}
      </main>
    </div>
  );
}
