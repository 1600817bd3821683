// The rollouts the Policies page last sent to the 3D view, for the 3D page's caption:
// GET /api/viewer reports the drawn demos but not the drawn rollouts. In memory only;
// the 3D page trusts it only while the viewer draws no demos (demos replace rollouts).
import type { Policy, RolloutSummary } from "../api/types";

export interface ShownRollouts {
  policy: Pick<Policy, "id" | "algo" | "task">;
  /** The starts asked for, in order: the answer names the position drawn ("left" → "P1"). */
  starts: string[];
  rollouts: RolloutSummary[];
}

let shown: ShownRollouts | null = null;

export function rememberRollouts(value: ShownRollouts | null): void {
  shown = value;
}

export function shownRollouts(): ShownRollouts | null {
  return shown;
}
