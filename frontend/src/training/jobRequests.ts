// The Train form → the bodies of POST /api/jobs. Pure: the form holds raw input text,
// these decide what is sent, and say why not when the server would only answer 422.
import type { Algo, Dataset, JobRequest, Preset, Task } from "../api/types";
import { DEFAULT_SHOT, SHOT_TASKS, type Shot, shotTitle } from "../teleop/shots";

export const ALGOS: readonly Algo[] = ["gail", "ppo", "bc", "td3"];
export const TASKS: readonly Task[] = ["base", "full"];

export const ALGO_LABELS: Record<Algo, string> = { gail: "GAIL", ppo: "PPO", bc: "BC", td3: "TD3" };

/** The server's presets (app.jobs.train.TRAIN_PRESETS), for the buttons' labels. */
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
  /** The move the policy learns (robot/shots.py); a dataset of one shot sets it. */
  shot: Shot;
  algo: Algo;
  seed: string;
  steps: string;
  /** Extra TrainConfig fields as a JSON object, "" for none. */
  config: string;
}

export const DEFAULT_TRAIN_FORM: TrainForm = {
  datasetVersion: null,
  task: "base",
  shot: DEFAULT_SHOT,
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

/** A whole number the way people type one ("1_000_000", "50,000"), or null. */
function wholeNumber(text: string): number | null {
  const trimmed = text.trim().replace(/[_,\s]/g, "");
  return /^\d+$/.test(trimmed) ? Number(trimmed) : null;
}

function integer(text: string, min: number, max: number): number | null {
  const n = wholeNumber(text);
  return n !== null && n >= min && n <= max ? n : null;
}

// The server's defaults the minimum depends on (app/jobs/train.py, app/jobs/learners.py):
// TrainConfig.n_envs, ROLLOUT_TRANSITIONS, TD3Config.learning_starts and train_freq.
const DEFAULT_N_ENVS = 8;
const ROLLOUT_TRANSITIONS = 2048;
const TD3_LEARNING_STARTS = 5000;
const TD3_TRAIN_FREQ = 4;

/** The smallest budget an algorithm trains with, and why, in the server's words. */
export interface StepsMinimum {
  steps: number;
  rule: string;
}

const count = (value: unknown): number | null => (typeof value === "number" && Number.isInteger(value) && value >= 0 ? value : null);
const part = (config: Record<string, unknown>, name: string): Record<string, unknown> => {
  const value = config[name];
  return value !== null && typeof value === "object" && !Array.isArray(value) ? (value as Record<string, unknown>) : {};
};
const n = (value: number) => value.toLocaleString("en-US");

/**
 * TrainConfig.min_timesteps (app/jobs/train.py), with the form's extra config: GAIL and PPO
 * train in whole PPO rollouts (n_envs x ppo.n_steps, or 2,048 transitions shared by the
 * envs); TD3 learns only after td3.learning_starts, then every td3.train_freq steps of
 * every env; BC counts epochs, so any budget does. The server checks the same (422).
 */
export function minimumSteps(algo: Algo, config: Record<string, unknown> = {}): StepsMinimum {
  const envs = count(config["n_envs"]) || DEFAULT_N_ENVS;
  if (algo === "gail" || algo === "ppo") {
    const perEnv = count(part(config, "ppo")["n_steps"]) || Math.max(1, Math.floor(ROLLOUT_TRANSITIONS / envs));
    const steps = perEnv * envs;
    const rollout = `${envs} envs x ${n(perEnv)} steps`;
    const rule =
      algo === "gail"
        ? `GAIL needs at least ${n(steps)} steps: it trains in rounds of one PPO rollout (${rollout})`
        : `PPO needs at least ${n(steps)} steps: it learns from whole rollouts (${rollout})`;
    return { steps, rule };
  }
  if (algo === "td3") {
    const td3 = part(config, "td3");
    const starts = count(td3["learning_starts"]) ?? TD3_LEARNING_STARTS;
    const trainFreq = count(td3["train_freq"]) || TD3_TRAIN_FREQ;
    const steps = starts + trainFreq * envs;
    const rule = `TD3 needs at least ${n(steps)} steps: it starts learning after ${n(starts)} (td3.learning_starts), then every ${n(trainFreq * envs)} (${envs} envs x ${trainFreq} steps)`;
    return { steps, rule };
  }
  return { steps: 1, rule: "BC trains for bc.n_epochs epochs, whatever the steps" };
}

/** What is wrong with the steps field for the form's algorithm and config, or null. */
export function stepsProblem(form: TrainForm): string | null {
  const parsed = parseConfig(form.config);
  const minimum = minimumSteps(form.algo, parsed.ok ? parsed.config : {});
  const steps = wholeNumber(form.steps);
  if (steps === null) {
    return minimum.steps > 1
      ? `steps must be a whole number: ${ALGO_LABELS[form.algo]} needs at least ${n(minimum.steps)}`
      : `steps must be a whole number from 1 to ${n(MAX_STEPS)}`;
  }
  if (steps < minimum.steps) return minimum.steps > 1 ? minimum.rule : `steps must be a whole number from 1 to ${n(MAX_STEPS)}`;
  if (steps > MAX_STEPS) return `steps must be at most ${n(MAX_STEPS)}`;
  return null;
}

/** Why the form's shot cannot train with its control or its dataset, or null. The server
 * says the same (422 for the control, 409 for a dataset of other shots). */
export function shotProblem(form: TrainForm, dataset?: Dataset | null): string | null {
  const tasks = SHOT_TASKS[form.shot];
  if (!tasks.includes(form.task)) {
    return `${shotTitle(form.shot)} needs ${tasks.join(" or ")} control, not ${form.task}`;
  }
  if (needsDataset(form.algo) && dataset && dataset.shots.length > 0) {
    if (dataset.shots.length > 1) {
      return `${dataset.name} mixes shots (${dataset.shots.map(shotTitle).join(", ")}): train on a dataset of one shot`;
    }
    const [held] = dataset.shots;
    if (held !== undefined && held !== form.shot) {
      return `${dataset.name} holds ${shotTitle(held)} demos, not ${shotTitle(form.shot)}`;
    }
  }
  return null;
}

/** The form after choosing dataset version `version`: its shot (and control), when all its demos share one. */
export function withDataset(form: TrainForm, version: number | null, datasets: Dataset[] | null): TrainForm {
  const dataset = (datasets ?? []).find((d) => d.version_id === version);
  const next = { ...form, datasetVersion: version };
  const [shot] = dataset?.shots ?? [];
  const [task] = dataset?.tasks ?? [];
  if (dataset?.shots.length === 1 && shot !== undefined) next.shot = shot;
  if (dataset?.tasks.length === 1 && (task === "base" || task === "full")) next.task = task;
  return next;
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
  const shot = shotProblem(form);
  if (shot !== null) return { ok: false, error: shot };
  // A dolly-in is the server's default: its requests stay as they were before the shots.
  const settings = form.shot === DEFAULT_SHOT || "shot" in config.config ? config.config : { ...config.config, shot: form.shot };
  const seed = integer(form.seed, 0, MAX_SEED);
  if (mode !== "paper" && seed === null) return { ok: false, error: `seed must be a whole number from 0 to ${MAX_SEED}` };
  let steps: number | null = null;
  if (mode === "custom") {
    const problem = stepsProblem(form);
    if (problem !== null) return { ok: false, error: problem };
    steps = wholeNumber(form.steps);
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
    config: settings,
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
