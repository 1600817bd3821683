import { describe, expect, it } from "vitest";
import { interventionText, interventionTitle } from "./interventions";

describe("interventionText", () => {
  it("says how much of a rollout the person drove", () => {
    expect(interventionText({ intervention_share: 0.25 })).toBe("you drove 25%");
    expect(interventionText({ intervention_share: 0.001 })).toBe("you drove 1%"); // never a 0% that was not
    expect(interventionText({ intervention_share: 0 })).toBe("policy only");
  });

  it("says nothing of a take the person drove alone", () => {
    expect(interventionText({ intervention_share: null })).toBeNull();
  });

  it("names the policy in the tooltip", () => {
    expect(interventionTitle({ intervention_share: 0.5, policy_id: 4 })).toContain("policy 4");
  });
});
