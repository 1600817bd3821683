import { useEffect, useState } from "preact/hooks";
import { type TeleopState, teleop } from "./client";

/** The teleop client's state, re-rendering on each change. */
export function useTeleop(): TeleopState {
  const [state, setState] = useState<TeleopState>(() => teleop.getState());
  useEffect(() => {
    setState(teleop.getState());
    return teleop.subscribe(setState);
  }, []);
  return state;
}
