import { useEffect, useRef } from "preact/hooks";
import { teleop } from "../teleop/client";

/**
 * The live camera: each binary frame becomes an object URL on the <img>. The src is
 * set on the element directly (30 frames a second need no re-render), a frame that
 * arrives while the previous one is still decoding replaces the queued one, and an
 * old URL is revoked once its successor has loaded, so at most two are ever alive.
 */
export function CameraView({ live }: { live: boolean }) {
  const img = useRef<HTMLImageElement>(null);
  useEffect(() => {
    const element = img.current;
    if (!element) return;
    let shown: string | null = null;
    let loading: string | null = null;
    let queued: Blob | null = null;

    const show = (frame: Blob) => {
      if (loading) {
        queued = frame;
        return;
      }
      loading = URL.createObjectURL(frame);
      element.src = loading;
    };
    const settle = () => {
      if (!loading) return;
      if (shown) URL.revokeObjectURL(shown);
      shown = loading;
      loading = null;
      if (queued) {
        const next = queued;
        queued = null;
        show(next);
      }
    };
    element.addEventListener("load", settle);
    element.addEventListener("error", settle);
    const unsubscribe = teleop.onFrame(show);
    return () => {
      unsubscribe();
      element.removeEventListener("load", settle);
      element.removeEventListener("error", settle);
      if (shown) URL.revokeObjectURL(shown);
      if (loading) URL.revokeObjectURL(loading);
    };
  }, []);
  return (
    <div class={`camera ${live ? "live" : "stale"}`}>
      <img ref={img} data-testid="camera-view" alt="Robot camera view" width={320} height={240} />
      {!live && <div class="camera-overlay">no camera feed</div>}
    </div>
  );
}
