import { describe, expect, it } from "vitest";
import type { DatasetWithSelection } from "../api/types";
import { datasetMadeMessage, describeLeftOut, leftOutOf, leftOutReason, selectionSummary } from "./datasetSelection";

const saved = { excluded: false, status: "saved", deleted_at: null };

describe("leftOutReason", () => {
  it("keeps saved demos and names why the others stay out, worst first", () => {
    expect(leftOutReason(saved)).toBeNull();
    expect(leftOutReason({ ...saved, excluded: true })).toBe("excluded");
    expect(leftOutReason({ ...saved, status: "incomplete" })).toBe("incomplete");
    expect(leftOutReason({ ...saved, status: "recording" })).toBe("recording");
    expect(leftOutReason({ ...saved, excluded: true, deleted_at: "2026-01-01T00:00:00Z" })).toBe("trashed");
  });
});

describe("leftOutOf", () => {
  it("counts the selected demos it knows, across pages", () => {
    const known = new Map([
      [1, saved],
      [2, { ...saved, excluded: true }],
      [3, { ...saved, status: "incomplete" }],
    ]);
    expect(leftOutOf([1, 2, 3, 99], known)).toEqual(["excluded", "incomplete"]); // 99: not seen, the server decides
  });
});

describe("the words", () => {
  it("says how many of the selection are left out, and why", () => {
    expect(selectionSummary(7, [])).toBe("7 selected");
    expect(selectionSummary(7, ["excluded"])).toBe("7 selected, 1 excluded left out");
    expect(selectionSummary(4, [], "matching the filter")).toBe("4 matching the filter");
    expect(describeLeftOut(["excluded", "incomplete", "excluded", "trashed"])).toBe(
      "1 in the trash, 1 interrupted and 2 excluded",
    );
  });

  it("words the server's answer once the dataset is made", () => {
    const dataset = {
      id: 3,
      name: "best",
      version: 1,
      version_id: 5,
      demo_count: 5,
      selected: 7,
      left_out: [
        { id: 2, reason: "excluded" },
        { id: 11, reason: "incomplete" },
      ],
      excluded_included: [],
    } as unknown as DatasetWithSelection;
    expect(datasetMadeMessage(dataset)).toBe(
      '7 selected, 1 interrupted and 1 excluded left out: dataset 3 "best" version 1 (version id 5) with 5 demos',
    );
  });
});
