import { useEffect, useRef } from "preact/hooks";
import { teleop } from "../teleop/client";
import { showFrames } from "./showFrames";

/** The live camera of the teleop session (showFrames says how frames reach the <img>). */
export function CameraView({ live }: { live: boolean }) {
  const img = useRef<HTMLImageElement>(null);
  useEffect(() => {
    const element = img.current;
    if (!element) return;
    return showFrames(element, (show) => teleop.onFrame(show));
  }, []);
  return (
    <div class={`camera ${live ? "live" : "stale"}`}>
      <img ref={img} data-testid="camera-view" alt="Robot camera view" width={320} height={240} />
      {!live && <div class="camera-overlay">no camera feed</div>}
    </div>
  );
}
