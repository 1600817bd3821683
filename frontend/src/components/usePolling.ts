import { useEffect, useRef } from "preact/hooks";

/**
 * Call `tick` every `intervalMs` while `enabled` and the tab is visible. The next call
 * waits for the last one to settle (a slow server never gets overlapping requests); a
 * hidden tab stops polling, and showing it again polls at once.
 */
export function usePolling(tick: () => Promise<unknown> | void, intervalMs: number, enabled: boolean): void {
  const latest = useRef(tick);
  latest.current = tick;
  useEffect(() => {
    if (!enabled) return;
    let timer: ReturnType<typeof setTimeout> | undefined;
    let stopped = false;
    let running = false;
    const schedule = () => {
      if (stopped || document.hidden || timer !== undefined || running) return;
      timer = setTimeout(run, intervalMs);
    };
    const run = async () => {
      timer = undefined;
      running = true;
      try {
        await latest.current();
      } catch {
        // The tick shows its own errors; polling goes on.
      } finally {
        running = false;
        schedule();
      }
    };
    const onVisibility = () => {
      if (document.hidden) {
        clearTimeout(timer);
        timer = undefined;
      } else if (!running) {
        clearTimeout(timer);
        void run();
      }
    };
    schedule();
    document.addEventListener("visibilitychange", onVisibility);
    return () => {
      stopped = true;
      clearTimeout(timer);
      document.removeEventListener("visibilitychange", onVisibility);
    };
  }, [enabled, intervalMs]);
}
