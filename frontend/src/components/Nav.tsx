import { ROUTES, ROUTE_LABELS, type Route, routeHref } from "../router";
import { useTeleop } from "../teleop/useTeleop";

export function Nav({ route }: { route: Route }) {
  const { telemetry, connection } = useTeleop();
  // Recording keeps going on other pages; say so in the nav so it is never forgotten.
  const state = connection.kind === "connected" ? telemetry?.recording.state : undefined;
  return (
    <header class="nav">
      <span class="brand">Dolly Studio</span>
      <nav>
        {ROUTES.map((r) => (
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
    </header>
  );
}
