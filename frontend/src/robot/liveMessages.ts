// The robot live feed's messages (`/ws/robots/{id}/live`, app/api/routes/live.py documents
// them; the models are app/robots/live.py): JSON text frames `status`, `step`, `safety`,
// `takeover`, `run_finished`, and binary camera frames, a one-byte tag then a JPEG. Parsed and checked
// here, at the boundary, so that the page trusts what it draws.

/** First byte of a binary frame: the robot's camera, or its sim twin's. */
export const REAL_FRAME = 0x01;
export const SIM_FRAME = 0x02;
/** Close code of the feed for a robot that does not exist. */
export const CLOSE_NOT_FOUND = 4404;

export type Camera = "real" | "sim";

/** One control step, real or sim: framing in frame units (120 x 80), area in percent,
 * pose in metres and radians (subject at the origin), t in seconds since the run started. */
export interface LiveSample {
  t: number;
  x: number;
  y: number;
  area: number;
  visible: boolean;
  pose_x: number;
  pose_y: number;
  yaw: number;
  pan: number;
  tilt: number;
  reward: number;
}

export interface LiveRunInfo {
  id: number;
  /** queued or running. */
  status: string;
  start: string;
  seed: number | null;
  policy_id: number;
  campaign_id: number | null;
}

export interface LiveStatus {
  type: "status";
  robot_id: number;
  online: boolean;
  deployed_policy_id: number | null;
  /** none, pending, ready, refused or error. */
  deploy_status: string;
  deploy_reason: string;
  run: LiveRunInfo | null;
}

/** Who chose a step's action: the deployed policy, or an operator taking over. */
export type Driver = "policy" | "operator";

export interface LiveStep {
  type: "step";
  run_id: number;
  step: number;
  real: LiveSample;
  action: number[];
  /** Absent from a studio older than takeovers: the policy drove. */
  driver?: Driver;
  /** The twin's step (its last one, held, once its episode ended); null without a twin. */
  sim: LiveSample | null;
  sim_ended: boolean;
  sim_outcome: string | null;
}

export interface LiveSafety {
  type: "safety";
  run_id: number | null;
  /** estop, watchdog, subject_lost, studio_lost, max_time or clamped. */
  event: string;
  detail: string;
  step: number | null;
}

/** An operator took over the run (`start`, `step` the first step they drove) or handed it
 * back (`end`, `step` the last, `steps` how many). */
export interface LiveTakeover {
  type: "takeover";
  run_id: number;
  event: "start" | "end";
  step: number;
  steps: number;
  /** `end`: released, stale (no input for 250 ms) or run_ended. */
  reason: string;
}

/** One takeover of a run, as the run's log keeps it. */
export interface TakeoverLog {
  started_step: number;
  ended_step: number;
  steps: number;
  reason: string;
}

export interface LiveRunFinished {
  type: "run_finished";
  run_id: number;
  /** finished, stopped or failed. */
  status: string;
  outcome: string | null;
  reason: string;
  steps: number;
  total_reward: number | null;
  sim_total_reward: number | null;
  /** The run's takeovers, in order (absent from a studio older than takeovers). */
  takeovers?: TakeoverLog[];
  /** The steps an operator drove, of `steps`. */
  operator_steps?: number;
}

export type LiveMessage = LiveStatus | LiveStep | LiveSafety | LiveTakeover | LiveRunFinished;

export interface LiveFrame {
  camera: Camera;
  jpeg: Blob;
}

type Json = Record<string, unknown>;

const isObject = (v: unknown): v is Json => typeof v === "object" && v !== null && !Array.isArray(v);
const isNumber = (v: unknown): v is number => typeof v === "number" && Number.isFinite(v);
const isInteger = (v: unknown): v is number => Number.isInteger(v);
const isString = (v: unknown): v is string => typeof v === "string";
const orNull =
  <T>(check: (v: unknown) => v is T) =>
  (v: unknown): v is T | null =>
    v === null || check(v);

const orAbsent =
  <T>(check: (v: unknown) => v is T) =>
  (v: unknown): v is T | undefined =>
    v === undefined || check(v);
const isDriver = (v: unknown): v is Driver => v === "policy" || v === "operator";

function isTakeoverLog(v: unknown): v is TakeoverLog {
  return isObject(v) && isInteger(v.started_step) && isInteger(v.ended_step) && isInteger(v.steps) && isString(v.reason);
}

const SAMPLE_NUMBERS = ["t", "x", "y", "area", "pose_x", "pose_y", "yaw", "pan", "tilt", "reward"] as const;

function isSample(v: unknown): v is LiveSample {
  return isObject(v) && typeof v.visible === "boolean" && SAMPLE_NUMBERS.every((key) => isNumber(v[key]));
}

function isRunInfo(v: unknown): v is LiveRunInfo {
  return (
    isObject(v) &&
    isInteger(v.id) &&
    isString(v.status) &&
    isString(v.start) &&
    orNull(isInteger)(v.seed) &&
    isInteger(v.policy_id) &&
    orNull(isInteger)(v.campaign_id)
  );
}

const CHECKS: Record<LiveMessage["type"], (v: Json) => boolean> = {
  status: (v) =>
    isInteger(v.robot_id) &&
    typeof v.online === "boolean" &&
    orNull(isInteger)(v.deployed_policy_id) &&
    isString(v.deploy_status) &&
    isString(v.deploy_reason) &&
    orNull(isRunInfo)(v.run),
  step: (v) =>
    isInteger(v.run_id) &&
    isInteger(v.step) &&
    isSample(v.real) &&
    Array.isArray(v.action) &&
    v.action.every(isNumber) &&
    orAbsent(isDriver)(v.driver) &&
    orNull(isSample)(v.sim) &&
    typeof v.sim_ended === "boolean" &&
    orNull(isString)(v.sim_outcome),
  safety: (v) => orNull(isInteger)(v.run_id) && isString(v.event) && isString(v.detail) && orNull(isInteger)(v.step),
  takeover: (v) =>
    isInteger(v.run_id) &&
    (v.event === "start" || v.event === "end") &&
    isInteger(v.step) &&
    isInteger(v.steps) &&
    isString(v.reason),
  run_finished: (v) =>
    isInteger(v.run_id) &&
    isString(v.status) &&
    orNull(isString)(v.outcome) &&
    isString(v.reason) &&
    isInteger(v.steps) &&
    orNull(isNumber)(v.total_reward) &&
    orNull(isNumber)(v.sim_total_reward) &&
    (v.takeovers === undefined || (Array.isArray(v.takeovers) && v.takeovers.every(isTakeoverLog))) &&
    orAbsent(isInteger)(v.operator_steps),
};

/** A text frame of the feed; null when it is not JSON, not a known message, or malformed
 * (ignored, not fatal: a newer server may send more than this page knows). */
export function parseLiveMessage(text: string): LiveMessage | null {
  let value: unknown;
  try {
    value = JSON.parse(text);
  } catch {
    return null;
  }
  if (!isObject(value) || !isString(value.type) || !Object.hasOwn(CHECKS, value.type)) return null;
  const check = CHECKS[value.type as LiveMessage["type"]];
  return check(value) ? (value as unknown as LiveMessage) : null;
}

/** A binary frame → which camera and its JPEG (typed, so an <img> shows it); null for an
 * empty frame or an unknown tag. The JPEG is a view of the buffer, not a copy. */
export function parseFrame(data: ArrayBuffer): LiveFrame | null {
  if (data.byteLength < 2) return null;
  const tag = new Uint8Array(data, 0, 1)[0];
  const camera: Camera | null = tag === REAL_FRAME ? "real" : tag === SIM_FRAME ? "sim" : null;
  if (!camera) return null;
  return { camera, jpeg: new Blob([new Uint8Array(data, 1)], { type: "image/jpeg" }) };
}

/** ws:// or wss:// to the robot's feed on the page's own host (the studio serves the UI). */
export function liveUrl(loc: { protocol: string; host: string }, robotId: number): string {
  const scheme = loc.protocol === "https:" ? "wss:" : "ws:";
  return `${scheme}//${loc.host}/ws/robots/${robotId}/live`;
}
