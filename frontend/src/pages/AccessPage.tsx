import type { Me } from "../api/types";
import { AccessTokens } from "../components/AccessTokens";
import { AccessUsers } from "../components/AccessUsers";
import { whyNot } from "../auth/roles";

/** Access (admins): API tokens and users. */
export function AccessPage({ me }: { me: Me }) {
  const blocked = whyNot(me, "admin");
  if (blocked !== null) {
    return (
      <div class="notice error" role="alert" data-testid="access-blocked">
        The Access page manages API tokens and users: it {blocked}.
      </div>
    );
  }
  return (
    <div class="access">
      <AccessTokens />
      <AccessUsers me={me} />
    </div>
  );
}
