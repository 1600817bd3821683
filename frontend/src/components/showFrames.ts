/**
 * Show a stream of JPEG frames on an <img>: each frame becomes an object URL set on the
 * element directly (30 frames a second need no re-render), a frame that arrives while the
 * previous one is still decoding replaces the queued one, and an old URL is revoked once
 * its successor has loaded, so at most two are ever alive. Returns the teardown.
 */
export function showFrames(
  element: HTMLImageElement,
  subscribe: (show: (frame: Blob) => void) => () => void,
  onShown?: () => void,
): () => void {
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
  const settle = (event: Event) => {
    if (!loading) return;
    if (shown) URL.revokeObjectURL(shown);
    shown = loading;
    loading = null;
    if (event.type === "load") onShown?.();
    if (queued) {
      const next = queued;
      queued = null;
      show(next);
    }
  };
  element.addEventListener("load", settle);
  element.addEventListener("error", settle);
  const unsubscribe = subscribe(show);
  return () => {
    unsubscribe();
    element.removeEventListener("load", settle);
    element.removeEventListener("error", settle);
    if (shown) URL.revokeObjectURL(shown);
    if (loading) URL.revokeObjectURL(loading);
  };
}
