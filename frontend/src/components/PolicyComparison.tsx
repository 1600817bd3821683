import type { Policy } from "../api/types";
import { COMPARISON_ROWS, comparisonRows, comparisonTitle } from "../training/comparison";
import type { ExpertFigure } from "../training/expert";

const capitalised = (text: string) => text.charAt(0).toUpperCase() + text.slice(1);

/** The selected policies side by side, a column each, the best of each row marked. */
export function PolicyComparison({
  policies,
  experts,
  onClose,
}: {
  policies: readonly Policy[];
  /** The scripted expert's figures by task: a row for the return's scale. */
  experts: ReadonlyMap<string, ExpertFigure>;
  onClose: () => void;
}) {
  const rows = comparisonRows(policies, COMPARISON_ROWS, experts);
  return (
    <section class="panel comparison" data-testid="policy-comparison">
      <header>
        <h3 data-testid="policy-comparison-title">{comparisonTitle(policies)}</h3>
        <button type="button" class="small" data-testid="policy-comparison-close" onClick={onClose}>
          Close
        </button>
      </header>
      <div class="table-wrap">
        <table class="demos compare">
          <thead>
            <tr>
              <th />
              {policies.map((p) => (
                <th key={p.id} data-policy-id={p.id}>
                  policy {p.id}
                  <div class="muted small-text">
                    {p.algo} · {p.task} · seed {p.seed}
                  </div>
                  {!p.ready && (
                    <div class="status-badge not-ready" title={p.readiness}>
                      not ready
                    </div>
                  )}
                </th>
              ))}
            </tr>
          </thead>
          <tbody>
            {rows.map((row, r) => {
              const groupStart = row.group !== undefined && rows[r - 1]?.group !== row.group;
              return (
                <tr key={row.id} data-testid="comparison-row" data-metric={row.id} class={groupStart ? "group-start" : ""}>
                  <th scope="row" title={row.better ? `${row.better} is better` : "no better direction"}>
                    {row.help ? <abbr title={`${row.help}${row.better ? ` ${capitalised(row.better)} is better.` : ""}`}>{row.label}</abbr> : row.label}
                  </th>
                  {row.cells.map((cell, i) => {
                    const best = row.best.has(i);
                    return (
                      <td key={i} class={`num ${best ? "best" : ""}`} data-best={best ? "true" : undefined}>
                        {cell}
                      </td>
                    );
                  })}
                </tr>
              );
            })}
          </tbody>
        </table>
      </div>
    </section>
  );
}
