// What of a Library selection goes into a dataset, and the words that say so. The server
// decides (`leave_out` in app/library/datasets.py); this mirrors its rule so that the bulk bar can
// say before the click what will be left out, and words the server's answer after it.
import type { DatasetWithSelection, Demo, LeftOutReason } from "../api/types";

/** Worst first, as the server orders them: a trashed, excluded demo counts as trashed. */
const REASONS: readonly LeftOutReason[] = ["trashed", "recording", "incomplete", "excluded"];

const WORDS: Record<LeftOutReason, string> = {
  trashed: "in the trash",
  recording: "still recording",
  incomplete: "interrupted",
  excluded: "excluded",
};

type Judged = Pick<Demo, "excluded" | "status" | "deleted_at">;

/** Why `demo` stays out of a dataset made from a selection, or null if it goes in. */
export function leftOutReason(demo: Judged): LeftOutReason | null {
  if (demo.deleted_at !== null) return "trashed";
  if (demo.status === "recording") return "recording";
  if (demo.status !== "saved") return "incomplete";
  return demo.excluded ? "excluded" : null;
}

/** The reasons of the selected demos that will be left out, of those whose state is known
 * (a demo selected on another page is known from when it was shown). */
export function leftOutOf(selected: Iterable<number>, known: ReadonlyMap<number, Judged>): LeftOutReason[] {
  const reasons: LeftOutReason[] = [];
  for (const id of selected) {
    const demo = known.get(id);
    const reason = demo ? leftOutReason(demo) : null;
    if (reason) reasons.push(reason);
  }
  return reasons;
}

/** "1 excluded and 2 interrupted": how many are left out, by reason, worst first. */
export function describeLeftOut(reasons: Iterable<LeftOutReason>): string {
  const counts = new Map<LeftOutReason, number>();
  for (const reason of reasons) counts.set(reason, (counts.get(reason) ?? 0) + 1);
  const parts = REASONS.filter((r) => counts.has(r)).map((r) => `${counts.get(r)} ${WORDS[r]}`);
  return parts.length <= 1 ? (parts[0] ?? "") : `${parts.slice(0, -1).join(", ")} and ${parts[parts.length - 1]}`;
}

/** "7 selected, 1 excluded left out" (or "7 selected" when nothing is); `how` the demos
 * were chosen: "selected", or "matching the filter". */
export function selectionSummary(selected: number, leftOut: readonly LeftOutReason[], how = "selected"): string {
  const chosen = `${selected} ${how}`;
  return leftOut.length === 0 ? chosen : `${chosen}, ${describeLeftOut(leftOut)} left out`;
}

/** What the Library says once a dataset is made: the selection, then the dataset. */
export function datasetMadeMessage(dataset: DatasetWithSelection, how = "selected"): string {
  const summary = selectionSummary(dataset.selected, dataset.left_out.map((item) => item.reason), how);
  const excluded = dataset.excluded_included.length;
  const warning = excluded > 0 ? ` (${excluded} excluded went in, as asked)` : "";
  const demos = `${dataset.demo_count} demo${dataset.demo_count === 1 ? "" : "s"}`;
  return `${summary}: dataset ${dataset.id} "${dataset.name}" version ${dataset.version} (version id ${dataset.version_id}) with ${demos}${warning}`;
}
