// A corrected policy rollout in words: how much of it the person drove. The server keeps
// the share of steps the person took over (`intervention_share`, null for a plain take).
import type { Demo } from "../api/types";

/** "you drove 25%" for a rollout the person took over, "policy only" for one they did
 * not touch, null for a take the person drove alone. */
export function interventionText(demo: Pick<Demo, "intervention_share">): string | null {
  const share = demo.intervention_share;
  if (share === null || share === undefined) return null;
  if (share <= 0) return "policy only";
  return `you drove ${Math.max(1, Math.round(share * 100))}%`;
}

/** The badge's tooltip: which policy drove the rest. */
export function interventionTitle(demo: Pick<Demo, "intervention_share" | "policy_id">): string {
  const policy = demo.policy_id == null ? "a policy" : `policy ${demo.policy_id}`;
  return `A rollout of ${policy}: the steps where you took over with the pad are kept as corrections.`;
}
