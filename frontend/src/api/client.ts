// The one typed HTTP client of the app. Paths and bodies are checked against the
// spec (openapi.json → schema.d.ts); URLs are relative because the UI is served by
// the same FastAPI server as /api.
import createClient from "openapi-fetch";
import type { paths } from "./schema";
import { toSearchParams } from "./listQuery";
import type { DemoListQuery } from "./types";

export const api = createClient<paths>({
  // An absolute base (this page's origin) rather than "": Request() needs a full URL
  // outside a browser document, and it is the same thing inside one.
  baseUrl: typeof location === "undefined" ? "http://localhost" : location.origin,
});

/** A failed API call: `status` 0 means the server could not be reached at all. */
export class ApiError extends Error {
  constructor(
    message: string,
    readonly status: number,
  ) {
    super(message);
    this.name = "ApiError";
  }

  get unreachable(): boolean {
    return this.status === 0;
  }
}

/** FastAPI answers `{"detail": "..."}` or, for 422s, `{"detail": [{loc, msg}, ...]}`. */
export function describeError(body: unknown, status: number): string {
  if (body && typeof body === "object" && "detail" in body) {
    const detail = (body as { detail: unknown }).detail;
    if (typeof detail === "string") return detail;
    if (Array.isArray(detail)) {
      return detail
        .map((item) => {
          if (item && typeof item === "object") {
            const { loc, msg } = item as { loc?: unknown; msg?: unknown };
            const where = Array.isArray(loc) ? loc.join(".") : "";
            return where ? `${where}: ${String(msg)}` : String(msg);
          }
          return String(item);
        })
        .join("; ");
    }
  }
  return `HTTP ${status}`;
}

/** The text to show for a failed call: the server's `detail`, or why there was no answer. */
export function errorMessage(error: unknown): string {
  return error instanceof Error ? error.message : String(error);
}

interface FetchResult<T> {
  data?: T;
  error?: unknown;
  response: Response;
}

type UnauthorizedListener = (detail: string) => void;
const unauthorizedListeners = new Set<UnauthorizedListener>();

/**
 * Be told whenever an API call answers 401 (not signed in, or the session ended): the
 * one place the app learns that it must show the sign-in page (src/auth/session.ts).
 */
export function onUnauthorized(listener: UnauthorizedListener): () => void {
  unauthorizedListeners.add(listener);
  return () => unauthorizedListeners.delete(listener);
}

export interface CallOptions {
  /** A 401 is this call's own answer (a wrong password), not a sign that the session ended. */
  ownUnauthorized?: boolean;
}

/** Await an openapi-fetch call and give its data, or throw an ApiError saying why. */
export async function call<T>(request: Promise<FetchResult<T>>, options: CallOptions = {}): Promise<T> {
  let result: FetchResult<T>;
  try {
    result = await request;
  } catch (error) {
    // fetch() itself rejects only when there was no HTTP answer (server down, offline).
    throw new ApiError(`server unreachable (${error instanceof Error ? error.message : String(error)})`, 0);
  }
  const { response } = result;
  if (!response.ok) {
    const error = new ApiError(describeError(result.error, response.status), response.status);
    if (response.status === 401 && !options.ownUnauthorized) unauthorizedListeners.forEach((listener) => listener(error.message));
    throw error;
  }
  return result.data as T;
}

/**
 * GET /api/demos. The query goes through our own serializer so the URL is exactly
 * what `toSearchParams` (unit-tested) builds: repeated `tag`, no empty params.
 */
export function listDemos(query: DemoListQuery, signal?: AbortSignal) {
  return call(
    api.GET("/api/demos", {
      params: { query },
      querySerializer: (q) => toSearchParams(q as DemoListQuery).toString(),
      ...(signal ? { signal } : {}),
    }),
  );
}

export function trajectoryUrl(demoId: number): string {
  return `/api/demos/${demoId}/trajectory`;
}
