import { describe, expect, it } from "vitest";
import type { Sim2RealReport } from "../api/types";
import { MISSING, cellNumber, errorCell, errorTables, framedCell, framedTable, randomText, reportIsEmpty, startLabel, tableII } from "./reportTables";

const comparison = (sim: number | null, real: number | null, srcc: number | null) => ({ sim, real, srcc });
const cell = (error: number | null) => ({ error, relative_pct: error === null ? null : error * 10 });
const count = (framed: number, runs: number) => ({ runs, framed, rate: runs === 0 ? null : framed / runs });
const NONE_FRAMED = { real: count(0, 0), sim: count(0, 0) };

/** A report as app/robots/sim2real.py makes it: runs from the centre start only. */
const REPORT: Sim2RealReport = {
  policy_id: 3,
  robot_id: null,
  campaign_id: null,
  runs: 5,
  starts: [
    { start: "left", position: "P1", runs: 0, successes: 0, framed: NONE_FRAMED, reward: { sim: null, real: null }, area: comparison(null, null, null), x: comparison(null, null, null), y: comparison(null, null, null) },
    { start: "centre", position: "P3", runs: 3, successes: 2, framed: { real: count(1, 3), sim: count(2, 3) }, reward: { sim: 41.234, real: 38.5 }, area: comparison(9.8, 9.1, 0.912), x: comparison(60.2, 58.77, 0.5), y: comparison(40, 41.2, null) },
    { start: "right", position: "P5", runs: 0, successes: 0, framed: NONE_FRAMED, reward: { sim: null, real: null }, area: comparison(null, null, null), x: comparison(null, null, null), y: comparison(null, null, null) },
  ],
  errors: ["area", "x", "y"].map((metric, i) => ({
    metric,
    target: [10, 60, 40][i]!,
    rows: [
      { start: "left", position: "P1", runs: 0, real: cell(null), sim: cell(null) },
      { start: "centre", position: "P3", runs: 3, real: { error: 0.9, relative_pct: 9 }, sim: { error: 0.2, relative_pct: 2 } },
      { start: "right", position: "P5", runs: 0, real: cell(null), sim: cell(null) },
    ],
  })),
  random: { runs: 2, successes: 1, rate: 0.5, framed: { real: count(0, 2), sim: count(1, 2) } },
  framed_x_tolerance: 12,
  framed_y_tolerance: 8,
};

describe("tableII", () => {
  it("has a row per canonical start with sim, real and SRCC of each metric", () => {
    const table = tableII(REPORT);
    expect(table.header).toHaveLength(14);
    expect(table.groups?.map((g) => g.span).reduce((a, b) => a + b)).toBe(table.header.length);
    expect(table.groups?.map((g) => g.label)).toEqual(["", "Reward", "Object area", "X position", "Y position"]);
    expect(table.rows[1]).toEqual(["Centre (P3)", "3", "2 / 3", "41.23", "38.50", "9.80", "9.10", "0.91", "60.20", "58.77", "0.50", "40.00", "41.20", MISSING]);
    expect(table.rows[0]?.slice(0, 4)).toEqual(["Left (P1)", "0", MISSING, MISSING]);
  });

  it("explains SRCC as the Pearson correlation that app/robots/sim2real.py computes", () => {
    const table = tableII(REPORT);
    expect(table.paper).toBe("Table II");
    expect(table.caption).toContain("the correlation (Pearson's)");
    expect(table.caption).not.toContain("Spearman");
  });
});

describe("errorTables", () => {
  it("are Tables III-V, area, x and y, with the error relative to the target", () => {
    const tables = errorTables(REPORT);
    expect(tables.map((t) => t.id)).toEqual(["table-iii", "table-iv", "table-v"]);
    expect(tables.map((t) => t.title)).toEqual([
      "Final object area error (target 10)",
      "Final x position error (target 60)",
      "Final y position error (target 40)",
    ]);
    expect(tables.map((t) => t.paper)).toEqual(["Table III", "Table IV", "Table V"]);
    expect(tables[0]?.rows[1]).toEqual(["Centre (P3)", "3", "0.90 (9.0%)", "0.20 (2.0%)"]);
    expect(tables[0]?.rows[0]).toEqual(["Left (P1)", "0", MISSING, MISSING]);
  });
});

describe("cells and the random starts", () => {
  it("formats like the server's Markdown", () => {
    expect(cellNumber(1.005, 1)).toBe("1.0");
    expect(cellNumber(null)).toBe(MISSING);
    expect(cellNumber(Number.NaN)).toBe(MISSING);
    expect(errorCell({ error: 1.5, relative_pct: null })).toBe(MISSING);
    expect(startLabel("right", "P5")).toBe("Right (P5)");
    expect(randomText(REPORT.random)).toBe("0 of 2 runs were framed (0.0%); 1 of 2 runs completed the shot (50.0%).");
    expect(randomText({ runs: 0, successes: 0, rate: null, framed: NONE_FRAMED })).toBe(
      `0 of 0 runs were framed (${MISSING}); 0 of 0 runs completed the shot (${MISSING}).`,
    );
    expect(reportIsEmpty(REPORT)).toBe(false);
    expect(reportIsEmpty({ ...REPORT, runs: 0 })).toBe(true);
  });
});

describe("framedTable", () => {
  it("comes first: per start and over the random starts, framed real and sim beside completed", () => {
    const table = framedTable(REPORT);
    expect(table.id).toBe("table-framed");
    expect(table.header).toEqual(["Start", "Runs", "Framed real", "Framed sim", "Completed real"]);
    expect(table.rows).toEqual([
      ["Left (P1)", "0", MISSING, MISSING, MISSING],
      ["Centre (P3)", "3", "1 / 3 (33.3%)", "2 / 3 (66.7%)", "2 / 3"],
      ["Right (P5)", "0", MISSING, MISSING, MISSING],
      ["Random", "2", "0 / 2 (0.0%)", "1 / 2 (50.0%)", "1 / 2"],
    ]);
    expect(table.caption).toContain("within 12 of x 60 and 8 of y 40");
    expect(table.caption).toContain("10% of the frame's width and height");
    expect(framedCell(count(0, 0))).toBe(MISSING); // no runs: not 0%
  });
});
