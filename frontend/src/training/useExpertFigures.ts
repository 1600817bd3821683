import { useEffect, useState } from "preact/hooks";
import { listJobs } from "../api/training";
import { type ExpertFigure, expertFigures } from "./expert";

/** The API answers at most 500 jobs a page: the newest finished ones hold the expert's. */
const JOB_LIMIT = 500;

/**
 * The scripted expert's figures by task, fetched once per page: empty until they come, and
 * empty for good when there are none (or the jobs cannot be read): the returns then show
 * without a scale, never with an error.
 */
export function useExpertFigures(): ReadonlyMap<string, ExpertFigure> {
  const [figures, setFigures] = useState<ReadonlyMap<string, ExpertFigure>>(new Map());
  useEffect(() => {
    const controller = new AbortController();
    listJobs({ status: "succeeded", limit: JOB_LIMIT }, controller.signal)
      .then((list) => setFigures(expertFigures(list.items)))
      .catch(() => undefined); // a scale is a help, not a need
    return () => controller.abort();
  }, []);
  return figures;
}
