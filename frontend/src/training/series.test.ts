import { describe, expect, it } from "vitest";
import type { MetricPoint } from "../api/types";
import { CURVE_DISC, CURVE_SUCCESS, axisSteps, curveSeries, curvesFor, lastValue, plotBounds, seriesOf } from "./series";

const point = (timesteps: number, values: Record<string, number>): MetricPoint => ({
  timesteps,
  values,
  created_at: "2026-12-12T10:00:00Z",
});

describe("seriesOf", () => {
  it("takes one key against timesteps, skipping points without it", () => {
    const points = [
      point(1024, { fps: 800 }), // no episode has ended yet: no mean_return
      point(2048, { fps: 1400, mean_return: -55.2 }),
      point(3072, { fps: 1500, mean_return: -62.9, success_rate: 0 }),
    ];
    const s = seriesOf(points, { key: "mean_return", label: "mean return", colour: "#fff" });
    expect(s.points).toEqual([
      [2048, -55.2],
      [3072, -62.9],
    ]);
    expect(seriesOf(points, { key: "disc_loss", label: "", colour: "" }).points).toEqual([]);
  });

  it("skips non-finite values and sorts by timesteps", () => {
    const points = [point(3000, { mean_return: 2 }), point(1000, { mean_return: Number.NaN }), point(2000, { mean_return: 1 })];
    expect(seriesOf(points, { key: "mean_return", label: "", colour: "" }).points).toEqual([
      [2000, 1],
      [3000, 2],
    ]);
  });

  it("gives each curve its series: GAIL's discriminator has loss and accuracy", () => {
    const points = [point(2048, { disc_loss: 0.69, disc_acc: 0.5 }), point(4096, { disc_loss: 0.6 })];
    const [loss, acc] = curveSeries(points, CURVE_DISC);
    expect(loss?.points).toEqual([
      [2048, 0.69],
      [4096, 0.6],
    ]);
    expect(acc?.points).toEqual([[2048, 0.5]]);
    expect(lastValue(loss!)).toBe(0.6);
    expect(curvesFor("gail").map((c) => c.testid)).toEqual(["job-curve-return", "job-curve-success", "job-curve-disc"]);
    expect(curvesFor("ppo").map((c) => c.testid)).toEqual(["job-curve-return", "job-curve-success"]);
    expect(curvesFor("bc").map((c) => c.testid)).toContain("job-curve-bc");
  });
});

describe("plotBounds", () => {
  it("is null with no points, x from 0, and a rate's fixed range", () => {
    expect(plotBounds([])).toBeNull();
    const [success] = curveSeries([point(1000, { success_rate: 0.2 }), point(5000, { success_rate: 0.4 })], CURVE_SUCCESS);
    expect(plotBounds([success!], CURVE_SUCCESS.range)).toEqual({ x: [0, 5000], y: [0, 1] });
  });

  it("pads a fitted range, and gives a flat line some height", () => {
    const bounds = plotBounds([{ key: "k", label: "", colour: "", points: [[10, 0], [20, 10]] }]);
    expect(bounds!.y[0]).toBeLessThan(0);
    expect(bounds!.y[1]).toBeGreaterThan(10);
    const flat = plotBounds([{ key: "k", label: "", colour: "", points: [[10, 5]] }]);
    expect(flat!.y[0]).toBeLessThan(5);
    expect(flat!.y[1]).toBeGreaterThan(5);
  });

  it("labels the step axis compactly", () => {
    expect(axisSteps(950)).toBe("950");
    expect(axisSteps(2500)).toBe("2.5k");
    expect(axisSteps(50_000)).toBe("50k");
    expect(axisSteps(1_000_000)).toBe("1M");
  });
});
