import { describe, expect, it } from "vitest";
import { ENOUGH_TAKES, type StudioProgress, currentStep, guideSteps } from "./firstRun";

const EMPTY: StudioProgress = { takes: 0, datasets: 0, policies: 0, training: 0, deployed: false };

describe("the first-run guide", () => {
  it("starts a new studio at capturing takes, and says how", () => {
    const steps = guideSteps(EMPTY);
    expect(steps.map((s) => s.id)).toEqual(["capture", "curate", "train", "deploy"]);
    const now = currentStep(steps)!;
    expect(now.id).toBe("capture");
    expect(now.route).toBe("capture");
    expect(now.status).toBe(`0 of ${ENOUGH_TAKES} takes`);
    expect(now.next).toContain("press Record");
  });

  it("moves on as the studio fills: takes, then a dataset, then a policy, then a robot", () => {
    expect(currentStep(guideSteps({ ...EMPTY, takes: 2 }))?.id).toBe("capture");
    expect(currentStep(guideSteps({ ...EMPTY, takes: ENOUGH_TAKES }))?.id).toBe("curate");
    expect(currentStep(guideSteps({ ...EMPTY, takes: 5, datasets: 1 }))?.id).toBe("train");
    expect(currentStep(guideSteps({ ...EMPTY, takes: 5, datasets: 1, policies: 2 }))?.id).toBe("deploy");
    expect(currentStep(guideSteps({ takes: 5, datasets: 1, policies: 2, training: 0, deployed: true }))).toBeNull();
  });

  it("says a policy is on its way while a job trains", () => {
    const train = guideSteps({ ...EMPTY, takes: 3, datasets: 1, training: 1 }).find((s) => s.id === "train")!;
    expect(train.status).toBe("1 job training");
    expect(train.next).toContain("Train page shows its progress");
  });

  it("goes on from the furthest step done, takes of their own or not", () => {
    // A dataset of the sample demos, no take of the filmmaker's: curating is done, capturing
    // still says it wants takes of their own, and the next step is training.
    const steps = guideSteps({ ...EMPTY, datasets: 1 });
    expect(steps.map((s) => s.done)).toEqual([false, true, false, false]);
    expect(currentStep(steps)?.id).toBe("train");
  });
});
