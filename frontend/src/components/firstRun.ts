// The first-run guide's four steps, from a take to a policy on the robot: which are done,
// which one the filmmaker is at, and what to do there. Pure: the counts come from the API
// (components/FirstRunGuide.tsx asks), so every rule here is unit-tested.
import type { Route } from "../router";

/** What the studio holds, as far as the guide needs to know. */
export interface StudioProgress {
  /** Saved takes recorded in this studio (source teleop, not trashed): not the samples. */
  takes: number;
  datasets: number;
  policies: number;
  /** Training jobs queued or running. */
  training: number;
  /** A robot runs a policy: deployed, and the robot said it is ready. */
  deployed: boolean;
}

/** "A few takes": enough to make a first dataset worth training on. */
export const ENOUGH_TAKES = 3;

export type StepId = "capture" | "curate" | "train" | "deploy";

export interface GuideStep {
  id: StepId;
  title: string;
  /** The page the step is done on. */
  route: Route;
  done: boolean;
  /** Where the step stands: "2 of 3 takes", "1 dataset". */
  status: string;
  /** What to do, when this is the step the filmmaker is at. */
  next: string;
}

const plural = (n: number, one: string, many: string) => `${n} ${n === 1 ? one : many}`;

export function guideSteps(progress: StudioProgress): GuideStep[] {
  const { takes, datasets, policies, training, deployed } = progress;
  return [
    {
      id: "capture",
      title: "Capture a few takes",
      route: "capture",
      done: takes >= ENOUGH_TAKES,
      status: takes >= ENOUGH_TAKES ? plural(takes, "take", "takes") : `${takes} of ${ENOUGH_TAKES} takes`,
      next:
        `On the Capture page, press Record, drive in to the subject until it fills the green box, press Stop, then ` +
        `Save. ${ENOUGH_TAKES} takes or more make a first dataset.`,
    },
    {
      id: "curate",
      title: "Curate them into a dataset",
      route: "library",
      done: datasets > 0,
      status: datasets > 0 ? plural(datasets, "dataset", "datasets") : "no dataset yet",
      next: "In the Library, rate the takes, exclude any you do not want, tick the good ones and press Make a dataset.",
    },
    {
      id: "train",
      title: "Train a policy",
      route: "train",
      done: policies > 0,
      status: policies > 0 ? plural(policies, "policy", "policies") : training > 0 ? `${plural(training, "job", "jobs")} training` : "no policy yet",
      next:
        training > 0
          ? "A policy is training: the Train page shows its progress. Once it finishes it is on the Policies page."
          : "On the Train page, pick your dataset and press Train GAIL on this dataset (quick).",
    },
    {
      id: "deploy",
      title: "Deploy it on the robot",
      route: "robot",
      done: deployed,
      status: deployed ? "a robot runs a policy" : "not deployed yet",
      next: "On the Robot page, pick the twin robot, deploy your policy, then press Run to watch it film.",
    },
  ];
}

/**
 * The step the filmmaker is at: the one after the furthest step done (a studio that trained
 * on the sample demos is at deploying, takes of its own or not); null once the last is done.
 */
export function currentStep(steps: readonly GuideStep[]): GuideStep | null {
  const furthest = steps.map((step) => step.done).lastIndexOf(true);
  return steps[furthest + 1] ?? null;
}
