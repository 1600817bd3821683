import { describe, expect, it } from "vitest";
import { ErrorSeries, MAX_POINTS, errorPct, errorRange, errorWords, framingError, latestError, stepRange } from "./framingErrors";
import type { LiveSample, LiveStep } from "./liveMessages";
import { SAMPLE } from "./liveFixtures";

const sample = (x: number, y: number, area: number, visible = true): LiveSample => ({ ...SAMPLE, x, y, area, visible });
const step = (n: number, real: LiveSample, sim: LiveSample | null, simEnded = false, runId = 7): LiveStep => ({
  type: "step",
  run_id: runId,
  step: n,
  real,
  action: [],
  sim,
  sim_ended: simEnded,
  sim_outcome: simEnded ? "success" : null,
});

describe("framingError", () => {
  it("is the signed distance from the targets x 60, y 40, area 10", () => {
    expect(framingError({ x: 60, y: 40, area: 10 })).toEqual({ x: 0, y: 0, area: 0 });
    expect(framingError({ x: 72, y: 30, area: 4.5 })).toEqual({ x: 12, y: -10, area: -5.5 });
  });
});

describe("ErrorSeries", () => {
  it("keeps a real and a sim point per step, and starts over for another run", () => {
    const series = new ErrorSeries();
    series.push(step(0, sample(50, 40, 2), sample(55, 42, 3)));
    series.push(step(1, sample(52, 41, 3), sample(57, 41, 4)));
    series.push(step(1, sample(99, 99, 99), sample(99, 99, 99))); // a repeated step: ignored
    expect(series.real.map((p) => [p.step, p.x, p.y, p.area])).toEqual([
      [0, -10, 0, -8],
      [1, -8, 1, -7],
    ]);
    expect(series.sim.map((p) => p.x)).toEqual([-5, -3]);
    series.push(step(0, sample(60, 40, 10), null, false, 8));
    expect(series.runId).toBe(8);
    expect(series.real).toHaveLength(1);
    expect(series.sim).toEqual([]);
  });

  it("ends the sim series at the twin's last step and keeps unseen steps as gaps", () => {
    const series = new ErrorSeries();
    series.push(step(0, sample(0, 0, 0, false), sample(60, 40, 9)));
    series.push(step(1, sample(61, 40, 9), sample(60, 40, 10), true)); // the twin's episode ends here
    series.push(step(2, sample(62, 40, 9), sample(60, 40, 10), true)); // held: not drawn
    expect(series.sim.map((p) => p.step)).toEqual([0, 1]);
    expect(series.real.map((p) => p.visible)).toEqual([false, true, true]);
    expect(latestError(series.real, "x")).toBe(2);
    expect(latestError([{ step: 0, visible: false, x: -60, y: -40, area: -10 }], "x")).toBeNull();
  });

  it("drops the oldest points past MAX_POINTS", () => {
    const series = new ErrorSeries();
    for (let n = 0; n < MAX_POINTS + 10; n++) series.push(step(n, sample(60, 40, 10), null));
    expect(series.real).toHaveLength(MAX_POINTS);
    expect(series.real[0]?.step).toBe(10);
  });
});

describe("errorRange / stepRange", () => {
  it("is symmetric about the target, fitted to the seen errors, never tiny", () => {
    const points = [
      { step: 3, visible: true, x: -12, y: 1, area: 0.5 },
      { step: 4, visible: false, x: -60, y: -40, area: -10 }, // unseen: does not count
      { step: 9, visible: true, x: 8, y: -2, area: -1 },
    ];
    const [lo, hi] = errorRange([points], "x");
    expect(hi).toBeCloseTo(13.2);
    expect(lo).toBeCloseTo(-13.2);
    expect(errorRange([points], "y")).toEqual([-5, 5]);
    expect(errorRange([], "area")).toEqual([-2, 2]);
    expect(stepRange([points, [{ step: 12, visible: true, x: 0, y: 0, area: 0 }]])).toEqual([3, 12]);
    expect(stepRange([[]])).toEqual([0, 1]);
    expect(stepRange([[points[0]!]])).toEqual([3, 4]);
  });
});

describe("errorWords", () => {
  it("reads an error as a share of the frame, in words that say which way", () => {
    expect(errorPct("x", 12)).toBeCloseTo(10); // 12 of the frame's 120 units of width
    expect(errorWords("x", 4)).toBe("right 3.3%");
    expect(errorWords("x", -6)).toBe("left 5.0%");
    expect(errorWords("y", 4)).toBe("below 5.0%"); // y runs down: 4 of 80 units below centre
    expect(errorWords("y", -8)).toBe("above 10.0%");
    expect(errorWords("area", -2)).toBe("too small 2.0%");
    expect(errorWords("area", 0.01)).toBe("on target");
  });
});
