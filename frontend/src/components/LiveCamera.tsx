import { useEffect, useRef, useState } from "preact/hooks";
import type { RobotLive } from "../robot/live";
import type { Camera } from "../robot/liveMessages";
import { showFrames } from "./showFrames";

const TITLES: Record<Camera, string> = { real: "Robot camera", sim: "Sim twin camera" };

/** One camera of the live feed; both already carry the framing overlay (drawn by the studio). */
export function LiveCamera({ live, camera }: { live: RobotLive; camera: Camera }) {
  const img = useRef<HTMLImageElement>(null);
  const [seen, setSeen] = useState(false);
  useEffect(() => {
    const element = img.current;
    if (!element) return;
    return showFrames(element, (show) => live.onFrame(camera, show), () => setSeen(true));
  }, [live, camera]);
  return (
    <figure class="live-camera">
      <figcaption>{TITLES[camera]}</figcaption>
      <div class={`camera ${seen ? "live" : "stale"}`}>
        <img ref={img} data-testid={`live-camera-${camera}`} alt={TITLES[camera]} width={320} height={240} />
        {!seen && <div class="camera-overlay">no frames yet: they come during a run</div>}
      </div>
    </figure>
  );
}
