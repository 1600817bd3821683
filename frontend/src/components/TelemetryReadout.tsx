import type { Telemetry } from "../teleop/protocol";

function fixed(value: number | undefined, digits: number): string {
  return value === undefined || !Number.isFinite(value) ? "—" : value.toFixed(digits);
}

export function TelemetryReadout({ telemetry }: { telemetry: Telemetry | null }) {
  const t = telemetry;
  const latency = t?.input.t != null ? performance.now() - t.input.t : null;
  const rows: [string, string, string][] = [
    ["telemetry-step", "step", t ? String(t.step) : "—"],
    ["telemetry-speed", "speed (m/s)", fixed(t?.speed_m_s, 2)],
    ["telemetry-area", "area (%, target 10)", fixed(t?.framing.area, 2)],
    ["telemetry-x", "x (target 60)", fixed(t?.framing.x, 1)],
    ["telemetry-y", "y (target 40)", fixed(t?.framing.y, 1)],
    ["telemetry-outcome", "outcome", t ? (t.outcome ?? "running") : "—"],
  ];
  return (
    <section class="panel telemetry">
      <h3>Telemetry</h3>
      <dl class="readout">
        {rows.map(([id, label, value]) => (
          <div key={id}>
            <dt>{label}</dt>
            <dd data-testid={id} class={id === "telemetry-outcome" && t?.outcome ? `outcome-${t.outcome}` : ""}>
              {value}
            </dd>
          </div>
        ))}
        <div>
          <dt>subject</dt>
          <dd data-testid="telemetry-visible">{t ? (t.framing.visible ? "in frame" : "out of frame") : "—"}</dd>
        </div>
        <div>
          <dt>input</dt>
          <dd data-testid="telemetry-input" class={t && t.input.fresh && t.input.deadman && t.input.connected ? "ok" : "muted"}>
            {t
              ? [
                  t.input.fresh ? "fresh" : "stale",
                  t.input.deadman ? "dead-man" : "no dead-man",
                  t.input.connected ? null : "pad disconnected",
                  latency !== null && latency >= 0 && latency < 10_000 ? `${latency.toFixed(0)} ms` : null,
                ]
                  .filter(Boolean)
                  .join(" · ")
              : "—"}
          </dd>
        </div>
      </dl>
    </section>
  );
}
