// Why a run stopped, in words a filmmaker can act on: the agent's safety layer names the
// event (`reason`), the page says what it means and what to do next.

/** The plain explanation of a safety stop, or null for a reason that needs none. */
export function stopHelp(reason: string): string | null {
  switch (reason) {
    case "watchdog":
      return (
        "The safety watchdog stopped the robot: its control loop fell behind and sent no command in time. " +
        "The machine is too busy to drive the robot in real time. Pause other heavy work (a training job), " +
        "give the agent a higher priority (docs/deploy.md), or untick “realtime” to run the twin as fast as it can."
      );
    case "subject_lost":
      return (
        "The subject was out of frame for over a second, so the robot stopped. " +
        "Try another start, or deploy a policy that frames more of its shots (Policies page)."
      );
    case "max_time":
      return "The run reached its time limit. Raise “max seconds” for a longer shot.";
    case "studio_lost":
      return "The robot lost its connection to the studio and stopped. Check the network, then run again.";
    case "estop":
      return "Stopped by the e-stop.";
    default:
      return null;
  }
}
