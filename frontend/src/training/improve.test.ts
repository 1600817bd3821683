import { describe, expect, it } from "vitest";
import {
  type CorrectionDataset,
  correctionDatasetLabel,
  defaultCorrectionDataset,
  improveRequest,
  lineageDetail,
  lineageText,
  methodsFor,
} from "./improve";

const dataset = (version_id: number, created_at: string, corrected = 0, ofPolicy = 0): CorrectionDataset => ({
  dataset_id: version_id,
  name: `set-${version_id}`,
  version_id,
  version: 1,
  created_at,
  demo_count: 3,
  corrected_demos: corrected,
  corrected_demos_of_policy: ofPolicy,
  corrected_steps: 120,
});

describe("the dataset offered to improve a policy with", () => {
  it("is the newest holding this policy's corrections, then anyone's, then the newest at all", () => {
    const old = dataset(1, "2026-01-01T10:00:00Z");
    const others = dataset(2, "2026-01-02T10:00:00Z", 2);
    const mine = dataset(3, "2026-01-03T10:00:00Z", 1, 1);
    const newest = dataset(4, "2026-01-04T10:00:00Z");
    expect(defaultCorrectionDataset([old, others, mine, newest])).toBe(3);
    expect(defaultCorrectionDataset([newest, old, others])).toBe(2);
    expect(defaultCorrectionDataset([old, newest])).toBe(4);
    expect(defaultCorrectionDataset([])).toBeNull();
  });

  it("says what each version holds of corrections", () => {
    expect(correctionDatasetLabel({ ...dataset(7, "2026-01-01T10:00:00Z", 3, 2), version: 2, corrected_steps: 1410 })).toBe(
      "set-7 v2 · 3 corrected rollouts (2 of this policy) · 1,410 steps to learn (version id 7)",
    );
    expect(correctionDatasetLabel(dataset(1, "2026-01-01T10:00:00Z"))).toContain("no corrected rollouts");
  });
});

describe("an improve job", () => {
  it("is a POST /api/jobs of kind improve with the method in its config", () => {
    expect(improveRequest(3, 7, "gail")).toEqual({ kind: "improve", policy_id: 3, dataset_version: 7, config: { method: "gail" } });
  });

  it("offers GAIL only for a policy GAIL can continue", () => {
    expect(methodsFor("bc")).toEqual(["bc", "gail"]);
    expect(methodsFor("gail")).toEqual(["bc", "gail"]);
    expect(methodsFor("ppo")).toEqual(["bc"]);
  });
});

describe("a policy's lineage", () => {
  const lineage = { parent_policy_id: 3, dataset_version_ids: [1, 2], method: "bc", corrected_steps: 80, base_steps: 900 };

  it("names the parent, the corrections and the base", () => {
    expect(lineageText({ lineage })).toBe("improved from policy 3 (BC) with dataset version 2 (corrections) + 1");
    expect(lineageText({ lineage: { ...lineage, method: "gail", dataset_version_ids: [5] } })).toBe(
      "improved from policy 3 (GAIL) with dataset version 5 (corrections) alone",
    );
  });

  it("says how many steps each part gave", () => {
    expect(lineageDetail({ ...lineage, base_steps: 1500 })).toBe("learned from 80 steps of the corrections (the person's) and 1,500 of the base demos");
  });

  it("is nothing for a policy trained from scratch", () => {
    expect(lineageText({ lineage: null })).toBeNull();
    expect(lineageText({})).toBeNull();
  });
});
