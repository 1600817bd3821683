import { describe, expect, it } from "vitest";
import {
  DEFAULT_TRAIN_FORM,
  PAPER_SEEDS,
  type TrainForm,
  buildRequests,
  needsDataset,
  parseConfig,
  presetLabel,
  stepsLabel,
} from "./jobRequests";

const form = (patch: Partial<TrainForm>): TrainForm => ({ ...DEFAULT_TRAIN_FORM, datasetVersion: 7, ...patch });

function requests(f: TrainForm, mode: Parameters<typeof buildRequests>[1]) {
  const built = buildRequests(f, mode);
  if (!built.ok) throw new Error(built.error);
  return built.requests;
}

describe("buildRequests: the paper preset", () => {
  it("queues three GAIL jobs, seeds 0, 1 and 2, of the paper preset", () => {
    const jobs = requests(form({ seed: "42", steps: "123" }), "paper");
    expect(jobs).toHaveLength(3);
    expect(jobs.map((j) => j.seed)).toEqual([0, 1, 2]);
    expect([...PAPER_SEEDS]).toEqual([0, 1, 2]);
    for (const job of jobs) {
      expect(job).toEqual({
        kind: "train",
        algo: "gail",
        task: "base",
        dataset_version: 7,
        // The server's preset decides the steps, not the steps field.
        total_timesteps: null,
        seed: job.seed,
        preset: "paper",
        config: {},
      });
    }
  });

  it("ignores an invalid seed field (the paper's seeds are fixed)", () => {
    expect(buildRequests(form({ seed: "x" }), "paper").ok).toBe(true);
  });
});

describe("buildRequests: quick and custom", () => {
  it("quick: one job of the quick preset with the form's seed", () => {
    expect(requests(form({ seed: "3", task: "full" }), "quick")).toEqual([
      { kind: "train", algo: "gail", task: "full", dataset_version: 7, total_timesteps: null, seed: 3, preset: "quick", config: {} },
    ]);
  });

  it("custom: the steps field, no preset, and the extra config", () => {
    const [job] = requests(form({ steps: " 200,000 ", seed: "1", config: '{"eval": {"episodes": 20}}' }), "custom");
    expect(job).toMatchObject({ total_timesteps: 200_000, seed: 1, preset: null, config: { eval: { episodes: 20 } } });
  });

  it("sends no dataset for PPO and TD3, which learn from the reward", () => {
    expect(needsDataset("ppo")).toBe(false);
    expect(needsDataset("td3")).toBe(false);
    expect(requests(form({ algo: "ppo" }), "quick")[0]?.dataset_version).toBeNull();
    expect(requests(form({ algo: "td3", datasetVersion: null }), "custom")[0]).toMatchObject({ algo: "td3", dataset_version: null });
  });

  it("refuses GAIL and BC without a dataset, and bad numbers, before asking the server", () => {
    for (const algo of ["gail", "bc"] as const) {
      const built = buildRequests(form({ algo, datasetVersion: null }), "quick");
      expect(built.ok).toBe(false);
      if (!built.ok) expect(built.error).toMatch(/choose a dataset/);
    }
    expect(buildRequests(form({ steps: "0" }), "custom").ok).toBe(false);
    expect(buildRequests(form({ steps: "1.5" }), "custom").ok).toBe(false);
    expect(buildRequests(form({ steps: "" }), "custom").ok).toBe(false);
    expect(buildRequests(form({ steps: "nonsense" }), "quick").ok).toBe(true); // presets ignore the field
    expect(buildRequests(form({ seed: "-1" }), "custom").ok).toBe(false);
    expect(buildRequests(form({ config: "[1]" }), "custom").ok).toBe(false);
  });
});

describe("parseConfig", () => {
  it("reads an object, or says why not", () => {
    expect(parseConfig("")).toEqual({ ok: true, config: {} });
    expect(parseConfig(' {"n_envs": 4} ')).toEqual({ ok: true, config: { n_envs: 4 } });
    expect(parseConfig("{").ok).toBe(false);
    expect(parseConfig("null").ok).toBe(false);
  });
});

describe("labels", () => {
  it("names the presets as the buttons do", () => {
    expect(presetLabel("gail", "quick")).toBe("Train GAIL on this dataset — quick (200k)");
    expect(presetLabel("gail", "paper")).toBe("Train GAIL on this dataset — paper (1M x 3 seeds)");
    expect(presetLabel("ppo", "quick")).toBe("Train PPO — quick (200k)");
    expect(stepsLabel(16_384)).toBe("16,384");
    expect(stepsLabel(2_000_000)).toBe("2M");
  });
});
