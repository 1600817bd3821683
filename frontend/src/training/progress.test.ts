import { describe, expect, it } from "vitest";
import { canCancel, jobInfo } from "./jobInfo";
import { anyActive, etaSeconds, etaText, formatDuration, isActive, parseTime, percent } from "./progress";

const START = "2026-12-12T10:00:00Z";
const at = (seconds: number) => Date.parse(START) + seconds * 1000;
const running = (progress: number, started_at: string | null = START) => ({ status: "running", progress, started_at });

describe("etaSeconds", () => {
  it("extrapolates the rate so far: a quarter done in 60 s leaves 180 s", () => {
    expect(etaSeconds(running(0.25), at(60))).toBeCloseTo(180);
    expect(etaSeconds(running(0.5), at(100))).toBeCloseTo(100);
    expect(etaSeconds(running(0.9), at(90))).toBeCloseTo(10);
  });

  it("has no estimate before there is progress, or for jobs not running", () => {
    expect(etaSeconds(running(0), at(60))).toBeNull();
    expect(etaSeconds(running(0.5, null), at(60))).toBeNull();
    expect(etaSeconds({ status: "queued", progress: 0, started_at: null }, at(60))).toBeNull();
    expect(etaSeconds({ status: "succeeded", progress: 1, started_at: START }, at(60))).toBeNull();
    expect(etaSeconds({ status: "failed", progress: 0.3, started_at: START }, at(60))).toBeNull();
    expect(etaSeconds(running(Number.NaN), at(60))).toBeNull();
  });

  it("is 0 once training is done, and never negative when the browser's clock is behind", () => {
    expect(etaSeconds(running(1), at(60))).toBe(0);
    expect(etaSeconds(running(0.5), at(-30))).toBe(0);
  });

  it("reads a timestamp without an offset as UTC", () => {
    expect(parseTime("2026-12-12T10:00:00")).toBe(Date.parse(START));
    expect(parseTime("2026-12-12T11:00:00+01:00")).toBe(Date.parse(START));
    expect(parseTime("2026-12-12T10:00:00.123456Z")).toBe(Date.parse(START) + 123);
    expect(parseTime(null)).toBeNull();
    expect(parseTime("soon")).toBeNull();
    expect(etaSeconds(running(0.25, "2026-12-12T10:00:00"), at(60))).toBeCloseTo(180);
  });
});

describe("etaText and formatDuration", () => {
  it("shows — until there is progress", () => {
    expect(etaText(running(0), at(60))).toBe("—");
    expect(etaText({ status: "queued", progress: 0, started_at: null }, at(0))).toBe("—");
    expect(etaText(running(0.25), at(60))).toBe("~3 min 00 s");
    expect(etaText(running(1), at(60))).toBe("finishing…");
  });

  it("writes seconds, minutes and hours", () => {
    expect(formatDuration(42.4)).toBe("42 s");
    expect(formatDuration(200)).toBe("3 min 20 s");
    expect(formatDuration(7500)).toBe("2 h 05 min");
    expect(formatDuration(-5)).toBe("0 s");
  });
});

describe("status helpers", () => {
  it("knows which jobs are live", () => {
    expect(isActive("queued")).toBe(true);
    expect(isActive("running")).toBe(true);
    expect(isActive("succeeded")).toBe(false);
    expect(anyActive([{ status: "failed" }, { status: "running" }])).toBe(true);
    expect(anyActive([{ status: "failed" }, { status: "cancelled" }])).toBe(false);
    expect(anyActive([])).toBe(false);
    expect(canCancel({ status: "running", cancel_requested: false })).toBe(true);
    expect(canCancel({ status: "running", cancel_requested: true })).toBe(false);
    expect(canCancel({ status: "succeeded", cancel_requested: false })).toBe(false);
  });

  it("writes progress as a whole, clamped percentage", () => {
    expect(percent(0.4231)).toBe("42%");
    expect(percent(0.999)).toBe("99%");
    expect(percent(1.2)).toBe("100%");
    expect(percent(-1)).toBe("0%");
  });
});

describe("jobInfo", () => {
  it("reads an improve job's learner and corrections from its config", () => {
    const config = { parent_policy_id: 3, dataset_version_id: 7, method: "gail", seed: 2, gail_timesteps: 100000 };
    expect(jobInfo({ kind: "improve", config })).toEqual({
      algo: "improve (gail)",
      task: null,
      datasetVersion: 7,
      seed: 2,
      totalTimesteps: 100000,
    });
    expect(jobInfo({ kind: "improve", config: { ...config, method: "bc" } }).totalTimesteps).toBeNull();
  });
  it("reads a train job's config, and an eval job's kind", () => {
    expect(jobInfo({ kind: "train", config: { algo: "gail", task: "base", dataset_version: 3, seed: 1, total_timesteps: 50000 } })).toEqual({
      algo: "gail",
      task: "base",
      datasetVersion: 3,
      seed: 1,
      totalTimesteps: 50000,
    });
    expect(jobInfo({ kind: "eval", config: { policy_id: 2, task: "full" } })).toEqual({
      algo: "eval",
      task: "full",
      datasetVersion: null,
      seed: null,
      totalTimesteps: null,
    });
  });
});
