// The sim-to-real report (GET /api/policies/{id}/sim2real, app/robots/sim2real.py) as the paper's
// Tables II-V, cell by cell. The cells are the server's Markdown's (`to_markdown`), so the
// page and the downloaded tables hold the same numbers; the page's titles and captions say
// in plain words what each table shows, the paper's table number beside them.
import type { ErrorCell, FramedCount, Sim2RealReport, SuccessRate } from "../api/types";
import { heightPct, widthPct } from "../components/format";

/** A cell without a value: no run from that start, or an undefined SRCC. */
export const MISSING = "n/a";

const METRICS = ["area", "x", "y"] as const;
const METRIC_TITLES: Record<string, string> = { area: "Object area", x: "X position", y: "Y position" };
const TABLE_NUMBERS = ["III", "IV", "V"];

export interface HeaderGroup {
  label: string;
  span: number;
}

export interface ReportTable {
  /** For data-testid: "table-ii", "table-iii", … */
  id: string;
  title: string;
  /** The paper's name for it ("Table II"), shown beside the plain title. */
  paper?: string;
  caption: string;
  /** An optional upper header row grouping the columns (Table II: reward, area, x, y). */
  groups?: HeaderGroup[];
  header: string[];
  rows: string[][];
}

export function cellNumber(value: number | null | undefined, digits = 2): string {
  return value == null || !Number.isFinite(value) ? MISSING : value.toFixed(digits);
}

/** "0.52 (5.2%)": the mean error and the error relative to the target. */
export function errorCell(cell: ErrorCell): string {
  if (cell.error === null || cell.relative_pct === null) return MISSING;
  return `${cell.error.toFixed(2)} (${cell.relative_pct.toFixed(1)}%)`;
}

/** "Left (P1)". */
export function startLabel(start: string, position: string): string {
  return `${start.charAt(0).toUpperCase()}${start.slice(1)} (${position})`;
}

/** Table II: per canonical start, sim vs real reward, final area, x and y, and each one's SRCC. */
export function tableII(report: Sim2RealReport): ReportTable {
  const header = ["Start", "Runs", "Completed", "sim", "real"];
  for (let i = 0; i < METRICS.length; i++) header.push("sim", "real", "SRCC");
  return {
    id: "table-ii",
    title: "Sim twin vs robot, per start",
    paper: "Table II",
    caption:
      "Means over the runs from each start: the reward added up over the run, the subject's final size (percent of " +
      "the frame) and its final position (frame units: the frame is 120 wide and 80 high, its centre at x 60, y 40). " +
      "SRCC, the correlation (Pearson's) of the run's sim and real step-by-step values: 1 when they rise and fall " +
      "together, 0 when unrelated.",
    groups: [
      { label: "", span: 3 },
      { label: "Reward", span: 2 },
      ...METRICS.map((m) => ({ label: METRIC_TITLES[m] ?? m, span: 3 })),
    ],
    header,
    rows: report.starts.map((row) => [
      startLabel(row.start, row.position),
      String(row.runs),
      row.runs === 0 ? MISSING : `${row.successes} / ${row.runs}`,
      cellNumber(row.reward.sim),
      cellNumber(row.reward.real),
      ...METRICS.flatMap((m) => [cellNumber(row[m].sim), cellNumber(row[m].real), cellNumber(row[m].srcc)]),
    ]),
  };
}

/** Tables III-V: the final framing error |final - target| of area, x and y, real and sim. */
export function errorTables(report: Sim2RealReport): ReportTable[] {
  return report.errors.map((table, i) => {
    const number = TABLE_NUMBERS[i] ?? String(i + 3);
    const title = (METRIC_TITLES[table.metric] ?? table.metric).toLowerCase();
    return {
      id: `table-${number.toLowerCase()}`,
      title: `Final ${title} error (target ${table.target})`,
      paper: `Table ${number}`,
      caption: "How far the final value ended from the target, |final - target|, averaged over the runs; in brackets, as a percent of the target.",
      header: ["Start", "Runs", "Real", "Sim"],
      rows: table.rows.map((row) => [startLabel(row.start, row.position), String(row.runs), errorCell(row.real), errorCell(row.sim)]),
    };
  });
}

const percent = (rate: number | null) => (rate === null ? MISSING : `${(100 * rate).toFixed(1)}%`);

/** "2 / 3 (66.7%)": framed runs of those counted; n/a without runs. */
export function framedCell(count: FramedCount): string {
  return count.rate === null ? MISSING : `${count.framed} / ${count.runs} (${percent(count.rate)})`;
}

const completedCell = (successes: number, runs: number) => (runs === 0 ? MISSING : `${successes} / ${runs}`);

/** "10% of the frame's width and height" (12 of 120, 8 of 80), or each share when they differ. */
function toleranceText(report: Sim2RealReport): string {
  const x = Math.round(widthPct(report.framed_x_tolerance));
  const y = Math.round(heightPct(report.framed_y_tolerance));
  return x === y ? `${x}% of the frame's width and height` : `${x}% of the frame's width, ${y}% of its height`;
}

/** The framed shots, per canonical start and over the random starts: the report's headline. */
export function framedTable(report: Sim2RealReport): ReportTable {
  const target = (metric: string) => report.errors.find((t) => t.metric === metric)?.target;
  const rows = report.starts.map((row) => ({ label: startLabel(row.start, row.position), runs: row.runs, successes: row.successes, framed: row.framed }));
  rows.push({ label: "Random", runs: report.random.runs, successes: report.random.successes, framed: report.random.framed });
  return {
    id: "table-framed",
    title: "Framed shots",
    caption:
      `Runs that completed the shot with the subject's centre within ${report.framed_x_tolerance} of x ${target("x") ?? 60} ` +
      `and ${report.framed_y_tolerance} of y ${target("y") ?? 40} (frame units: ${toleranceText(report)}) at the last step ` +
      "it was seen; sim: each " +
      "run's sim twin. Completed: the runs that completed the shot, framed or not.",
    header: ["Start", "Runs", "Framed real", "Framed sim", "Completed real"],
    rows: rows.map((r) => [r.label, String(r.runs), framedCell(r.framed.real), framedCell(r.framed.sim), completedCell(r.successes, r.runs)]),
  };
}

/** "30 of 75 runs were framed (40.0%); 52 of 75 runs completed the shot (69.3%)." (the server's `random_text`). */
export function randomText(random: SuccessRate): string {
  const framed = random.framed.real;
  return (
    `${framed.framed} of ${framed.runs} runs were framed (${percent(framed.rate)}); ` +
    `${random.successes} of ${random.runs} runs completed the shot (${percent(random.rate)}).`
  );
}

/** Nothing to tabulate: the policy has no run that ran to an outcome. */
export function reportIsEmpty(report: Sim2RealReport): boolean {
  return report.runs === 0;
}
