import { useEffect, useState } from "preact/hooks";
import { errorMessage } from "../api/client";
import { getSim2RealReport, sim2RealMarkdownUrl } from "../api/robots";
import type { Policy, Sim2RealReport as Report } from "../api/types";
import { type ReportTable, errorTables, framedTable, randomText, reportIsEmpty, tableII } from "../robot/reportTables";
import { SRCC_HELP } from "./metricHelp";

/** A header cell; the technical one (SRCC) carries its plain explanation as a tooltip. */
function HeaderCell({ text }: { text: string }) {
  if (text !== "SRCC") return <th>{text}</th>;
  return (
    <th>
      <abbr title={SRCC_HELP}>SRCC</abbr>
    </th>
  );
}

function Table({ table }: { table: ReportTable }) {
  return (
    <figure class="report-table" data-testid={table.id}>
      <figcaption>
        <strong>{table.title}</strong>
        {table.paper && <span class="muted small-text"> (the paper's {table.paper})</span>}
        <span class="muted small-text"> {table.caption}</span>
      </figcaption>
      <div class="table-wrap">
        <table class="demos compare">
          <thead>
            {table.groups && (
              <tr class="groups">
                {table.groups.map((g, i) => (
                  <th key={i} colSpan={g.span}>
                    {g.label}
                  </th>
                ))}
              </tr>
            )}
            <tr>
              {table.header.map((h, i) => (
                <HeaderCell key={i} text={h} />
              ))}
            </tr>
          </thead>
          <tbody>
            {table.rows.map((row, r) => (
              <tr key={r}>
                {row.map((cell, c) => (c === 0 ? <th key={c}>{cell}</th> : <td key={c} class="num">{cell}</td>))}
              </tr>
            ))}
          </tbody>
        </table>
      </div>
    </figure>
  );
}

interface Props {
  policies: readonly Policy[] | null;
  /** The policy to show first (the selected robot's deployed one). */
  suggested: number | null;
  /** Bumped when runs end, so the tables are fetched again. */
  reloadKey: number;
}

/** The sim-to-real report of one policy, from its runs on robots (the paper's Tables II-V). */
export function Sim2RealReport({ policies, suggested, reloadKey }: Props) {
  const [picked, setPicked] = useState<number | null>(null);
  const policyId = picked ?? suggested ?? policies?.[0]?.id ?? null;
  const [report, setReport] = useState<Report | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [loading, setLoading] = useState(false);
  const [refresh, setRefresh] = useState(0);

  useEffect(() => {
    if (policyId === null) return;
    const controller = new AbortController();
    setLoading(true);
    getSim2RealReport(policyId, controller.signal)
      .then((r) => {
        setReport(r);
        setError(null);
      })
      .catch((e: unknown) => {
        if (controller.signal.aborted) return;
        setReport(null);
        setError(`Could not load the report of policy ${policyId}: ${errorMessage(e)}`);
      })
      .finally(() => {
        if (!controller.signal.aborted) setLoading(false);
      });
    return () => controller.abort();
  }, [policyId, reloadKey, refresh]);

  const shown = report && report.policy_id === policyId ? report : null;
  return (
    <section class="panel sim2real-report" data-testid="sim2real-report">
      <h3>Sim-to-real report</h3>
      <div class="row">
        <label>
          policy
          <select data-testid="report-policy" value={policyId ?? ""} disabled={!policies || policies.length === 0} onChange={(e) => setPicked(Number(e.currentTarget.value))}>
            {(policies ?? []).map((p) => (
              <option key={p.id} value={p.id}>
                {p.id} · {p.algo} · {p.task}
                {p.ready ? "" : " · not ready"}
              </option>
            ))}
          </select>
        </label>
        <button type="button" class="small" data-testid="report-refresh" disabled={policyId === null} onClick={() => setRefresh((n) => n + 1)}>
          Refresh
        </button>
        {policyId !== null && (
          <a class="small" href={sim2RealMarkdownUrl(policyId)} target="_blank" rel="noreferrer" data-testid="report-markdown">
            Markdown
          </a>
        )}
        {loading && <span class="muted">loading…</span>}
      </div>
      {policies && policies.length === 0 && (
        <p class="muted" data-testid="report-no-policies">
          No policies yet: train one on the <a href="#/train">Train page</a>, then deploy it on a robot above.
        </p>
      )}
      {error && (
        <div class="notice error" role="alert" data-testid="report-error">
          {error}
        </div>
      )}
      {shown && reportIsEmpty(shown) && (
        <div class="empty" data-testid="report-empty">
          Policy {shown.policy_id} has no runs on a robot yet: deploy it, then run it or start a sim-to-real campaign.
        </div>
      )}
      {shown && !reportIsEmpty(shown) && (
        <div class="report-tables">
          <p class="muted" data-testid="report-runs">
            {shown.runs} run{shown.runs === 1 ? "" : "s"} (finished or stopped) of policy {shown.policy_id}.
          </p>
          <Table table={framedTable(shown)} />
          <Table table={tableII(shown)} />
          {errorTables(shown).map((t) => (
            <Table key={t.id} table={t} />
          ))}
          <p data-testid="report-random">
            <strong>Random starts:</strong> {randomText(shown.random)}
          </p>
        </div>
      )}
    </section>
  );
}
