import { useEffect, useState } from "preact/hooks";
import { IDLE_TAKEOVER, RobotTakeover, type TakeoverState } from "./takeover";

/** The takeover of the robot shown (none for null): its socket and pad poll only while
 * `running` (a run of that robot is running), re-rendering on each change. */
export function useRobotTakeover(robotId: number | null, running: boolean): TakeoverState {
  const [takeover, setTakeover] = useState<RobotTakeover | null>(null);
  const [state, setState] = useState<TakeoverState>(IDLE_TAKEOVER);
  useEffect(() => {
    if (robotId === null) {
      setTakeover(null);
      setState(IDLE_TAKEOVER);
      return;
    }
    const session = new RobotTakeover(robotId);
    setTakeover(session);
    setState(session.getState());
    const unsubscribe = session.subscribe(setState);
    return () => {
      unsubscribe();
      session.stop();
    };
  }, [robotId]);
  useEffect(() => {
    takeover?.setActive(running);
  }, [takeover, running]);
  return takeover && takeover.robotId === robotId ? state : IDLE_TAKEOVER;
}
