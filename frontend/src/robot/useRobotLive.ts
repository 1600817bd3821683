import { useEffect, useState } from "preact/hooks";
import { type LiveState, RobotLive } from "./live";

/** The live session of the robot shown (none for null), re-rendering on each change. A new
 * robot gets a new session: its socket, view and series start empty. */
export function useRobotLive(robotId: number | null): { live: RobotLive | null; state: LiveState | null } {
  const [live, setLive] = useState<RobotLive | null>(null);
  const [state, setState] = useState<LiveState | null>(null);
  useEffect(() => {
    if (robotId === null) {
      setLive(null);
      setState(null);
      return;
    }
    const session = new RobotLive(robotId);
    setLive(session);
    setState(session.getState());
    const unsubscribe = session.subscribe(setState);
    session.start();
    return () => {
      unsubscribe();
      session.stop();
    };
  }, [robotId]);
  return { live, state };
}
