// The Train form → the bodies of POST /api/jobs. Pure: the form holds raw input text,
// these decide what is sent, and say why not when the server would only answer 422.
import type { Algo, JobRequest, Preset, Task } from "../api/types";

export const ALGOS: readonly Algo[] = ["gail", "ppo", "bc", "td3"];
export const TASKS: readonly Task[] = ["base", "full"];

export const ALGO_LABELS: Record<Algo, string> = { gail: "GAIL", ppo: "PPO", bc: "BC", td3: "TD3" };

/** The server's presets (worker.config.TRAIN_PRESETS), for the buttons' labels. */
export const PRESET_STEPS: Record<Preset, number> = { quick: 200_000, paper: 1_000_000 };
/** The paper reports every method over three seeds. */
export const PAPER_SEEDS = [0, 1, 2] as const;

/** GAIL and BC learn from demonstrations; PPO and TD3 from the handcrafted reward. */
export function needsDataset(algo: Algo): boolean {
  return algo === "gail" || algo === "bc";
}

export interface TrainForm {
  /** A dataset *version* id (DatasetPublic.version_id), null: none chosen. */
  datasetVersion: number | null;
  task: Task;
  algo: Algo;
  seed: string;
  steps: string;
  /** Extra TrainConfig fields as a JSON object, "" for none. */
  config: string;
}

export const DEFAULT_TRAIN_FORM: TrainForm = {
  datasetVersion: null,
  task: "base",
  algo: "gail",
  seed: "0",
  steps: String(PRESET_STEPS.quick),
  config: "",
};

/** What a submit button asks for: the steps field, or one of the presets. */
export type SubmitMode = "custom" | Preset;

export type Built = { ok: true; requests: JobRequest[] } | { ok: false; error: string };

const MAX_SEED = 2 ** 31 - 1;
const MAX_STEPS = 100_000_000;

function integer(text: string, min: number, max: number): number | null {
  const trimmed = text.trim().replace(/[_,\s]/g, ""); // "1_000_000", "50,000"
  if (!/^\d+$/.test(trimmed)) return null;
  const n = Number(trimmed);
  return n >= min && n <= max ? n : null;
}

/** "" → {}; otherwise a JSON object, or the reason it is not one. */
export function parseConfig(text: string): { ok: true; config: Record<string, unknown> } | { ok: false; error: string } {
  if (text.trim() === "") return { ok: true, config: {} };
  let value: unknown;
  try {
    value = JSON.parse(text);
  } catch (error) {
    return { ok: false, error: `config is not JSON (${error instanceof Error ? error.message : String(error)})` };
  }
  if (value === null || typeof value !== "object" || Array.isArray(value)) {
    return { ok: false, error: 'config must be a JSON object, e.g. {"gail": {"bc_warm_start_epochs": 10}}' };
  }
  return { ok: true, config: value as Record<string, unknown> };
}

/**
 * The job(s) one button queues: custom → one job of the steps field; quick → one job
 * of the quick preset; paper → three jobs of the paper preset, seeds 0, 1 and 2. A
 * preset leaves `total_timesteps` to the server, so the preset is defined in one place.
 */
export function buildRequests(form: TrainForm, mode: SubmitMode): Built {
  const dataset = needsDataset(form.algo);
  if (dataset && form.datasetVersion === null) {
    return { ok: false, error: `${ALGO_LABELS[form.algo]} learns from demonstrations: choose a dataset (make one in the Library).` };
  }
  const config = parseConfig(form.config);
  if (!config.ok) return config;
  const seed = integer(form.seed, 0, MAX_SEED);
  if (mode !== "paper" && seed === null) return { ok: false, error: `seed must be a whole number from 0 to ${MAX_SEED}` };
  let steps: number | null = null;
  if (mode === "custom") {
    steps = integer(form.steps, 1, MAX_STEPS);
    if (steps === null) return { ok: false, error: `steps must be a whole number from 1 to ${MAX_STEPS.toLocaleString("en-US")}` };
  }
  const request = (s: number): JobRequest => ({
    kind: "train",
    algo: form.algo,
    task: form.task,
    // PPO and TD3 ignore demonstrations: sending none keeps their policies from
    // claiming a dataset they never saw.
    dataset_version: dataset ? form.datasetVersion : null,
    total_timesteps: steps,
    seed: s,
    preset: mode === "custom" ? null : mode,
    config: config.config,
  });
  const seeds = mode === "paper" ? [...PAPER_SEEDS] : [seed ?? 0];
  return { ok: true, requests: seeds.map(request) };
}

/** "50k", "1M", "16,384": the buttons' and table's step counts. */
export function stepsLabel(steps: number): string {
  if (steps >= 1_000_000 && steps % 1_000_000 === 0) return `${steps / 1_000_000}M`;
  if (steps >= 1000 && steps % 1000 === 0) return `${steps / 1000}k`;
  return steps.toLocaleString("en-US");
}

/** "Train GAIL on this dataset — quick (200k)"; the reward-only algorithms have no dataset. */
export function presetLabel(algo: Algo, preset: Preset): string {
  const what = needsDataset(algo) ? `Train ${ALGO_LABELS[algo]} on this dataset` : `Train ${ALGO_LABELS[algo]}`;
  const size = preset === "paper" ? `${stepsLabel(PRESET_STEPS.paper)} x ${PAPER_SEEDS.length} seeds` : stepsLabel(PRESET_STEPS.quick);
  return `${what} — ${preset} (${size})`;
}
