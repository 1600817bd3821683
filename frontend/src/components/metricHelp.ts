// The short plain explanations behind the figures' technical names, shown as tooltips
// (and read by screen readers) wherever the figure is: one wording for every page.

export const FRAMING_HELP = {
  x: "How far the subject's centre ended up left or right of the frame's centre, in percent of the frame's width (0%: centred).",
  y: "How far the subject's centre ended up above or below the frame's centre, in percent of the frame's height (0%: centred).",
  area: "How far the subject's size ended up from the target size, in percent points of the frame (the target: the subject fills 10% of the frame).",
} as const;

export const JERK_HELP =
  "Jerkiness: how abruptly the sticks' movements change (the mean squared jerk of the stick actions, " +
  "in 1/s⁶; k = thousands, M = millions). Lower is smoother.";

export const RETURN_HELP =
  "Return: the studio's reward for a shot, added up over the shot. It rewards bringing the subject to " +
  "the target size and completing the shot, and takes off for an off-centre subject, abrupt steering or " +
  "camera moves, and a failed shot (robot/reward.py). Higher is better; the scripted expert's, on the same " +
  "task, gives the scale.";

/** The export check's explanation, with the measured difference when there is one. */
export function exportHelp(maxAbsError: number | null): string {
  const measured = maxAbsError === null ? "" : ` Largest difference measured: ${maxAbsError.toExponential(1)}.`;
  return (
    "Export check (ONNX parity): the exported ONNX file, which a robot runs, gives the same actions as the " +
    `trained policy on 1000 test observations (actions run from -1 to 1).${measured}`
  );
}

/** SRCC as the sim-to-real report computes it (app/robots/sim2real.py, `srcc`). */
export const SRCC_HELP =
  "SRCC, the correlation (Pearson's) of each run's sim and real step-by-step values: 1 when the real " +
  "robot's values rise and fall together with its sim twin's, 0 when they are unrelated, " +
  "-1 when one rises as the other falls. Averaged over the runs of each start.";
