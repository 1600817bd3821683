import type { RolloutView } from "../teleop/rollout";

/**
 * Who drives the rollout now, big enough to read from the corner of an eye while the
 * operator watches the camera: blue while the policy drives, amber while you do (the
 * colours of the camera view's status strip). Announced politely to screen readers.
 */
export function DriverBadge({ view }: { view: RolloutView }) {
  return (
    <section
      class={`driver-badge driver-${view.phase}`}
      data-testid="driver-panel"
      data-phase={view.phase}
      data-steps={view.steps}
      data-intervention-steps={view.interventionSteps}
      aria-label={`Rollout of policy ${view.policyId}`}
    >
      <div class="driver-label" data-testid="driver" aria-live="polite">
        {view.label}
      </div>
      <div class="driver-details">
        <span data-testid="driver-share">{view.share}</span>
        <span class="muted"> · policy {view.policyId}</span>
      </div>
      <div class="driver-hint" data-testid="driver-hint">
        {view.hint}
      </div>
    </section>
  );
}
