import { afterEach, describe, expect, it, vi } from "vitest";
import { DEFAULT_TRAIN_FORM, buildRequests } from "../training/jobRequests";

afterEach(() => {
  vi.unstubAllGlobals();
  vi.resetModules();
});

const json = (body: unknown, status = 200) => new Response(JSON.stringify(body), { status, headers: { "content-type": "application/json" } });

/** The training module with fetch replaced; `seen` collects every request. */
async function trainingWith(answer: (request: Request) => Response) {
  const seen: { method: string; url: URL; body: unknown }[] = [];
  vi.stubGlobal(
    "fetch",
    vi.fn(async (request: Request) => {
      const text = await request.clone().text();
      seen.push({ method: request.method, url: new URL(request.url), body: text ? JSON.parse(text) : undefined });
      return answer(request);
    }),
  );
  return { api: await import("./training"), seen };
}

describe("training API calls", () => {
  it("POSTs each of the paper preset's three jobs to /api/jobs", async () => {
    const { api, seen } = await trainingWith(() => json({ id: seen.length }, 201));
    const built = buildRequests({ ...DEFAULT_TRAIN_FORM, datasetVersion: 4 }, "paper");
    if (!built.ok) throw new Error(built.error);
    for (const request of built.requests) await api.createJob(request);
    expect(seen.map((r) => `${r.method} ${r.url.pathname}`)).toEqual(Array(3).fill("POST /api/jobs"));
    expect(seen.map((r) => (r.body as { seed: number }).seed)).toEqual([0, 1, 2]);
    expect(seen[0]!.body).toMatchObject({ kind: "train", algo: "gail", dataset_version: 4, preset: "paper" });
  });

  it("follows a log with ?after= and filters policies by task and algo", async () => {
    const { api, seen } = await trainingWith(() => json([]));
    await api.getJobLogs(5, 17);
    await api.listPolicies({ task: "base", algo: "bc", limit: 500 });
    expect(seen[0]!.url.pathname + seen[0]!.url.search).toBe("/api/jobs/5/logs?after=17");
    expect(seen[1]!.url.pathname + seen[1]!.url.search).toBe("/api/policies?task=base&algo=bc&limit=500");
  });

  it("asks for the datasets to improve a policy with, and queues the improve job at /api/jobs", async () => {
    const { api, seen } = await trainingWith(() => json({ items: [] }));
    await api.listCorrectionDatasets(3);
    await api.createJob({ kind: "improve", policy_id: 3, dataset_version: 7, config: { method: "bc" } });
    expect(seen.map((r) => `${r.method} ${r.url.pathname}`)).toEqual(["GET /api/policies/3/correction-datasets", "POST /api/jobs"]);
    expect(seen[1]!.body).toMatchObject({ kind: "improve", policy_id: 3, dataset_version: 7 });
  });

  it("answers the viewer's 409 as an ApiError with the server's reason", async () => {
    const { api, seen } = await trainingWith(() => json({ detail: "the 3D viewer is not running" }, 409));
    const error = await api.showRollouts(3, ["left", "centre", "right"]).catch((e: unknown) => e);
    expect(error).toMatchObject({ status: 409, message: "the 3D viewer is not running" });
    expect(seen[0]).toMatchObject({ method: "PUT", body: { policy_id: 3, starts: ["left", "centre", "right"] } });
    expect(seen[0]!.url.pathname).toBe("/api/viewer/rollouts");
    expect(api.policyFileUrl(3, "onnx")).toBe("/api/policies/3/onnx");
  });
});
