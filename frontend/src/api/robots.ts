// The REST calls of the Robot page (app/api/routes/robots.py, policies.py's sim2real),
// one typed function each. Every one throws an ApiError carrying the server's `detail`.
import { api, call } from "./client";
import type { CampaignCreate, RobotBackend, RunCreate, Sim2RealReport } from "./types";

const opts = (signal?: AbortSignal) => (signal ? { signal } : {});
const robot = (id: number) => ({ params: { path: { robot_id: id } } });

export const listRobots = (signal?: AbortSignal) => call(api.GET("/api/robots", opts(signal)));
export const getRobot = (id: number, signal?: AbortSignal) => call(api.GET("/api/robots/{robot_id}", { ...robot(id), ...opts(signal) }));
/** The answer holds the robot's token: the only time the server shows it. */
export const createRobot = (name: string, backend: RobotBackend) => call(api.POST("/api/robots", { body: { name, backend } }));
export const deleteRobot = (id: number) => call(api.DELETE("/api/robots/{robot_id}", robot(id)));
/** A new token (shown this once); the old one stops working and the agent is disconnected. */
export const rotateToken = (id: number) => call(api.POST("/api/robots/{robot_id}/token", robot(id)));
export const revokeToken = (id: number) => call(api.DELETE("/api/robots/{robot_id}/token", robot(id)));

/** Deploy; a policy that is not ready (PolicyPublic.ready) is refused (409) unless `force`. */
export const deployPolicy = (id: number, policyId: number, force = false) =>
  call(api.POST("/api/robots/{robot_id}/deploy", { ...robot(id), body: { policy_id: policyId, force } }));
export const startRun = (id: number, body: RunCreate) => call(api.POST("/api/robots/{robot_id}/run", { ...robot(id), body }));
export const estopRobot = (id: number, reason = "") =>
  call(api.POST("/api/robots/{robot_id}/estop", { ...robot(id), body: { reason } }));

export const startCampaign = (id: number, body: CampaignCreate) =>
  call(api.POST("/api/robots/{robot_id}/sim2real", { ...robot(id), body }));
/** The robot's newest campaign; 404 when it has run none since the studio started. */
export const getCampaign = (id: number, signal?: AbortSignal) =>
  call(api.GET("/api/robots/{robot_id}/sim2real", { ...robot(id), ...opts(signal) }));
export const cancelCampaign = (id: number) => call(api.DELETE("/api/robots/{robot_id}/sim2real", robot(id)));

/** The report as JSON: the spec lists the Markdown answer too, but format=json never gives it. */
export const getSim2RealReport = (policyId: number, signal?: AbortSignal) =>
  call(
    api.GET("/api/policies/{policy_id}/sim2real", {
      params: { path: { policy_id: policyId }, query: { format: "json" } },
      ...opts(signal),
    }),
  ) as Promise<Sim2RealReport>;

/** The same tables as Markdown (a plain link: the browser shows or saves the text). */
export function sim2RealMarkdownUrl(policyId: number): string {
  return `/api/policies/${policyId}/sim2real?format=markdown`;
}
