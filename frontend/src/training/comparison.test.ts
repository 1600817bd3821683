import { describe, expect, it } from "vitest";
import type { Policy } from "../api/types";
import { bestIndices, comparisonRows } from "./comparison";
import { metric, onnxParity, outcomesText } from "./policyMetrics";

function policy(id: number, overall: Record<string, unknown> | null, byStart: Record<string, unknown> = {}, extra = {}): Policy {
  return {
    id,
    algo: "gail",
    task: "base",
    dataset_version_id: 1,
    job_id: id,
    seed: 0,
    total_timesteps: 50_000,
    metrics: overall === null ? {} : { overall, by_start: byStart, ...extra },
    artifacts: {},
    created_at: "2026-12-12T10:00:00Z",
  };
}

describe("bestIndices", () => {
  it("marks the highest or the lowest value", () => {
    expect([...bestIndices([0.2, 0.9, 0.5], "higher")]).toEqual([1]);
    expect([...bestIndices([3.1, 0.4, 2.0], "lower")]).toEqual([1]);
  });

  it("marks every tied column, skips missing values, and needs two values", () => {
    expect([...bestIndices([0.9, 0.5, 0.9], "higher")]).toEqual([0, 2]);
    expect([...bestIndices([0.1 + 0.2, 0.3, 0.5], "lower")]).toEqual([0, 1]);
    expect([...bestIndices([0, 0, 0], "higher")]).toEqual([]); // all equal: nothing stands out
    expect([...bestIndices([null, 4, null, 2], "higher")]).toEqual([1]);
    expect([...bestIndices([null, 4], "higher")]).toEqual([]);
    expect([...bestIndices([5], "lower")]).toEqual([]);
    expect([...bestIndices([1, 2], null)]).toEqual([]);
  });
});

describe("comparisonRows", () => {
  const a = policy(
    1,
    { success_rate: 0.8, mean_return: 10, std_return: 1, mean_final_area_error: 0.5, mean_jerk: 900 },
    { left: { success_rate: 0.7, mean_return: 9 }, random: { success_rate: 0.9, mean_return: 11 } },
    { onnx_parity_max_abs_error: 3e-7 },
  );
  const b = policy(
    2,
    { success_rate: 0.6, mean_return: 12, std_return: 4, mean_final_area_error: 0.2, mean_jerk: 1200 },
    { left: { success_rate: 0.9, mean_return: 8 } },
    { onnx_parity_max_abs_error: 1e-6 },
  );
  const rows = Object.fromEntries(comparisonRows([a, b, policy(3, null)]).map((r) => [r.id, r]));

  it("has a column per policy and the best per row", () => {
    expect(rows["success_rate"]!.values).toEqual([0.8, 0.6, null]);
    expect([...rows["success_rate"]!.best]).toEqual([0]);
    expect([...rows["mean_return"]!.best]).toEqual([1]);
    expect([...rows["mean_final_area_error"]!.best]).toEqual([1]);
    expect([...rows["mean_jerk"]!.best]).toEqual([0]);
    expect([...rows["onnx_parity"]!.best]).toEqual([0]);
    expect([...rows["std_return"]!.best]).toEqual([]); // spread has no better direction
  });

  it("compares per start group: left, centre, right, random", () => {
    expect(rows["left.success_rate"]!.values).toEqual([0.7, 0.9, null]);
    expect([...rows["left.success_rate"]!.best]).toEqual([1]);
    expect([...rows["left.mean_return"]!.best]).toEqual([0]);
    expect(rows["centre.success_rate"]!.values).toEqual([null, null, null]);
    expect([...rows["random.mean_return"]!.best]).toEqual([]); // one value only
    const groups = comparisonRows([a]).flatMap((r) => (r.group ? [r.group] : []));
    expect([...new Set(groups)]).toEqual(["left", "centre", "right", "random"]);
  });
});

describe("policyMetrics", () => {
  it("reads numbers only, null for anything else", () => {
    const p = policy(1, { success_rate: "high", mean_return: 3, outcomes: { success: 3, timeout: 9 } });
    expect(metric(p.metrics, "success_rate")).toBeNull();
    expect(metric(p.metrics, "mean_return")).toBe(3);
    expect(metric(p.metrics, "mean_return", "left")).toBeNull();
    expect(metric({}, "mean_return")).toBeNull();
    expect(onnxParity(p.metrics)).toBeNull();
    expect(outcomesText(p.metrics)).toBe("timeout 9, success 3");
  });
});
