import { describe, expect, it } from "vitest";
import type { JobPhase } from "../api/types";
import { currentPhase, jobEtaText, phaseEtaSeconds, phaseFraction, phaseText } from "./phase";

const START = "2026-12-12T10:00:00Z";
const at = (seconds: number) => Date.parse(START) + seconds * 1000;
const evaluating = (done: number, total = 100): JobPhase => ({ name: "evaluating", done, total, unit: "episodes", started_at: START });
const training: JobPhase = { name: "training", done: 0, total: null, unit: "", started_at: START };

describe("phaseText", () => {
  it("says the phase and, for a counted one, how far along it is", () => {
    expect(phaseText(evaluating(40))).toBe("evaluating 40/100 episodes");
    expect(phaseText(evaluating(40), false)).toBe("evaluating 40/100");
    expect(phaseText({ name: "loading_demos", done: 3, total: 6, unit: "demos", started_at: START })).toBe("loading demos 3/6");
    expect(phaseText(training)).toBe("training");
    expect(phaseText({ ...training, name: "exporting" })).toBe("exporting");
    expect(phaseText({ ...training, name: "choosing" })).toBe("choosing the best policy");
  });

  it("measures a counted phase's own progress, and none for the rest", () => {
    expect(phaseFraction(evaluating(40))).toBeCloseTo(0.4);
    expect(phaseFraction(evaluating(120))).toBe(1);
    expect(phaseFraction(training)).toBeNull();
    expect(phaseFraction(evaluating(0, 0))).toBeNull();
  });
});

describe("the phase of a job", () => {
  const job = (status: string, phase: JobPhase | null, progress = 1) => ({ status, phase, progress, started_at: START });

  it("is shown while the job runs only", () => {
    expect(currentPhase(job("running", evaluating(1)))?.name).toBe("evaluating");
    expect(currentPhase(job("succeeded", evaluating(100)))).toBeNull();
    expect(currentPhase(job("running", null))).toBeNull();
  });

  it("gives the ETA of the phase after training, never 'finishing…'", () => {
    // A quarter of the episodes in 10 s leaves 30 s.
    expect(phaseEtaSeconds(evaluating(25), at(10))).toBeCloseTo(30);
    expect(jobEtaText(job("running", evaluating(25)), at(10))).toBe("~30 s");
    expect(jobEtaText(job("running", evaluating(0)), at(10))).toBe("—");
    expect(jobEtaText(job("running", { ...training, name: "exporting" }), at(10))).toBe("—");
    // Training: the job's own ETA, as before; a job without phases still says "finishing…".
    expect(jobEtaText(job("running", training, 0.25), at(60))).toBe("~3 min 00 s");
    expect(jobEtaText(job("running", null, 1), at(60))).toBe("finishing…");
  });
});
