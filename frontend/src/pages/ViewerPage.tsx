import { useEffect, useState } from "preact/hooks";
import { ApiError } from "../api/client";
import { getViewer } from "../api/library";
import type { ViewerInfo } from "../api/types";

/** The viewer on the host this page came from: the studio reports its bind address
 * (127.0.0.1), which is another machine's loopback when the studio is opened remotely. */
export function viewerUrl(info: ViewerInfo, here: Location = location): string {
  if (info.port == null) return info.url ?? "";
  return `${here.protocol}//${here.hostname}:${info.port}`;
}

export function ViewerPage() {
  const [info, setInfo] = useState<ViewerInfo | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [reload, setReload] = useState(0);

  useEffect(() => {
    const controller = new AbortController();
    setError(null);
    getViewer(controller.signal)
      .then(setInfo)
      .catch((e: unknown) => {
        if (controller.signal.aborted) return;
        setError(e instanceof ApiError && e.unreachable ? "Server unreachable." : `Could not ask for the 3D viewer: ${String(e instanceof Error ? e.message : e)}`);
      });
    return () => controller.abort();
  }, [reload]);

  if (error) {
    return (
      <div class="viewer-message banner banner-unreachable" role="alert" data-testid="viewer-error">
        {error}{" "}
        <button type="button" class="small" onClick={() => setReload((n) => n + 1)}>
          Retry
        </button>
      </div>
    );
  }
  if (!info) return <div class="viewer-message muted">Loading…</div>;
  if (!info.available || !info.url) {
    return (
      <div class="viewer-message" data-testid="viewer-unavailable">
        <h2>The 3D viewer is not running</h2>
        <p>
          The studio was started without its 3D view (<code>dolly serve</code>). Start it with <code>dolly up</code> to look at
          trajectories in 3D.
        </p>
      </div>
    );
  }
  return (
    <div class="viewer">
      <div class="viewer-bar muted" data-testid="viewer-demos">
        {info.demo_ids.length > 0 ? `Showing demos ${info.demo_ids.join(", ")}` : "No demos selected: pick some in the Library and press “View in 3D”."}
      </div>
      <iframe data-testid="viewer-frame" src={viewerUrl(info)} title="3D viewer" allow="fullscreen" />
    </div>
  );
}
