// Improving a policy with a person's corrections (HG-DAgger, an improve job): which
// dataset version to offer first, the job request, and how a policy's lineage reads.
import type { components } from "../api/schema";
import type { JobRequest, Policy } from "../api/types";

export type CorrectionDataset = components["schemas"]["CorrectionDataset"];
export type PolicyLineage = components["schemas"]["PolicyLineage"];

export const IMPROVE_METHODS = ["bc", "gail"] as const;
export type ImproveMethod = (typeof IMPROVE_METHODS)[number];

/** "bc" is the server's default until the measurement says otherwise (docs/training.md). */
export const DEFAULT_IMPROVE_METHOD: ImproveMethod = "bc";

export const IMPROVE_METHOD_LABELS: Record<ImproveMethod, string> = {
  bc: "BC from scratch on the aggregate",
  gail: "GAIL, continuing this policy",
};

/** GAIL continues a policy's network: only GAIL's and BC's are of the generator's kind. */
export function methodsFor(algo: string): readonly ImproveMethod[] {
  return algo === "gail" || algo === "bc" ? IMPROVE_METHODS : ["bc"];
}

const newestFirst = (a: CorrectionDataset, b: CorrectionDataset) =>
  b.created_at.localeCompare(a.created_at) || b.version_id - a.version_id;

/**
 * The dataset version to offer first: the newest holding corrected rollouts of this
 * policy, else the newest holding anyone's corrections, else the newest of the task.
 */
export function defaultCorrectionDataset(items: readonly CorrectionDataset[]): number | null {
  const sorted = [...items].sort(newestFirst);
  const pick =
    sorted.find((d) => d.corrected_demos_of_policy > 0) ?? sorted.find((d) => d.corrected_demos > 0) ?? sorted[0];
  return pick?.version_id ?? null;
}

/** "corrections v2 · 3 corrected rollouts (2 of this policy) · 410 steps to learn (version id 7)". */
export function correctionDatasetLabel(d: CorrectionDataset): string {
  const rollouts =
    d.corrected_demos === 0
      ? "no corrected rollouts"
      : `${d.corrected_demos} corrected rollout${d.corrected_demos === 1 ? "" : "s"}` +
        (d.corrected_demos_of_policy > 0 ? ` (${d.corrected_demos_of_policy} of this policy)` : "");
  return `${d.name} v${d.version} · ${rollouts} · ${d.corrected_steps.toLocaleString("en-US")} steps to learn (version id ${d.version_id})`;
}

/** POST /api/jobs: an improve job of `policyId` with the corrections of `datasetVersion`. */
export function improveRequest(policyId: number, datasetVersion: number, method: ImproveMethod): JobRequest {
  return { kind: "improve", policy_id: policyId, dataset_version: datasetVersion, config: { method } };
}

/** "improved from policy 3 (BC) with dataset version 7 (corrections) + 2", or null for a policy trained from scratch. */
export function lineageText(policy: Pick<Policy, "lineage">): string | null {
  const lineage = policy.lineage;
  if (!lineage) return null;
  const versions = [...lineage.dataset_version_ids];
  const corrections = versions.pop();
  const base = versions.length > 0 ? ` + ${versions.join(" + ")}` : " alone";
  const method = lineage.method === "gail" ? "GAIL" : lineage.method.toUpperCase();
  return `improved from policy ${lineage.parent_policy_id} (${method}) with dataset version ${corrections ?? "?"} (corrections)${base}`;
}

/** What the lineage's steps were: the corrections' (the person's) and the base demos'. */
export function lineageDetail(lineage: PolicyLineage): string {
  const steps = (n: number) => n.toLocaleString("en-US");
  return `learned from ${steps(lineage.corrected_steps)} steps of the corrections (the person's) and ${steps(lineage.base_steps)} of the base demos`;
}
