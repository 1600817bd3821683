import { useEffect, useState } from "preact/hooks";
import { Nav } from "./components/Nav";
import { CapturePage } from "./pages/CapturePage";
import { LibraryPage } from "./pages/LibraryPage";
import { PoliciesPage } from "./pages/PoliciesPage";
import { RobotPage } from "./pages/RobotPage";
import { TrainPage } from "./pages/TrainPage";
import { ViewerPage } from "./pages/ViewerPage";
import { type Route, parseRoute } from "./router";

export function App() {
  const [route, setRoute] = useState<Route>(() => parseRoute(location.hash));
  useEffect(() => {
    const onHash = () => setRoute(parseRoute(location.hash));
    window.addEventListener("hashchange", onHash);
    return () => window.removeEventListener("hashchange", onHash);
  }, []);
  return (
    <div class="app">
      <Nav route={route} />
      <main class={`page page-${route}`}>
        {route === "capture" && <CapturePage />}
        {route === "library" && <LibraryPage />}
        {route === "train" && <TrainPage />}
        {route === "policies" && <PoliciesPage />}
        {route === "robot" && <RobotPage />}
        {route === "3d" && <ViewerPage />}
      </main>
    </div>
  );
}
