// The REST calls of the Train and Policies pages, one typed function each.
import { api, call } from "./client";
import type { JobRequest, JobStatus, PolicyListQuery } from "./types";

const opts = (signal?: AbortSignal) => (signal ? { signal } : {});
const job = (id: number) => ({ path: { job_id: id } });

export const listDatasets = (signal?: AbortSignal) =>
  call(api.GET("/api/datasets", { params: { query: { limit: 500 } }, ...opts(signal) }));

export const createJob = (body: JobRequest) => call(api.POST("/api/jobs", { body }));
export const listJobs = (query: { status?: JobStatus; limit?: number; offset?: number }, signal?: AbortSignal) =>
  call(api.GET("/api/jobs", { params: { query }, ...opts(signal) }));
export const getJob = (id: number, signal?: AbortSignal) =>
  call(api.GET("/api/jobs/{job_id}", { params: job(id), ...opts(signal) }));
export const getJobMetrics = (id: number, signal?: AbortSignal) =>
  call(api.GET("/api/jobs/{job_id}/metrics", { params: job(id), ...opts(signal) }));
/** The log lines after `after` (a log line id; 0: from the start). */
export const getJobLogs = (id: number, after: number, signal?: AbortSignal) =>
  call(api.GET("/api/jobs/{job_id}/logs", { params: { ...job(id), query: { after } }, ...opts(signal) }));
export const cancelJob = (id: number) => call(api.POST("/api/jobs/{job_id}/cancel", { params: job(id) }));

export const listPolicies = (query: PolicyListQuery, signal?: AbortSignal) =>
  call(api.GET("/api/policies", { params: { query }, ...opts(signal) }));
/** The datasets to improve a policy with, newest version first, with what each holds of corrections. */
export const listCorrectionDatasets = (policyId: number, signal?: AbortSignal) =>
  call(api.GET("/api/policies/{policy_id}/correction-datasets", { params: { path: { policy_id: policyId } }, ...opts(signal) }));

export const showRollouts = (policyId: number, starts: string[]) =>
  call(api.PUT("/api/viewer/rollouts", { body: { policy_id: policyId, starts } }));

export const POLICY_FILES = ["onnx", "contract", "model"] as const;
export type PolicyFile = (typeof POLICY_FILES)[number];

/** A policy's download (plain links: the browser saves the file, named by the server). */
export function policyFileUrl(policyId: number, file: PolicyFile): string {
  return `/api/policies/${policyId}/${file}`;
}
