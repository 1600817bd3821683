import { describe, expect, it } from "vitest";
import { ALL_DISABLED, controlsEnabled } from "./controls";

describe("controlsEnabled", () => {
  it("idle: only record (and the setup pickers)", () => {
    expect(controlsEnabled("idle")).toEqual({ record: true, stop: false, save: false, discard: false, setup: true });
  });

  it("recording and paused: stop, save, discard", () => {
    const expected = { record: false, stop: true, save: true, discard: true, setup: false };
    expect(controlsEnabled("recording")).toEqual(expected);
    expect(controlsEnabled("paused")).toEqual(expected);
  });

  it("stopped: save and discard", () => {
    expect(controlsEnabled("stopped")).toEqual({ record: false, stop: false, save: true, discard: true, setup: false });
  });

  it("nothing without telemetry, while disconnected, or while a save is in flight", () => {
    expect(controlsEnabled(undefined)).toEqual(ALL_DISABLED);
    expect(controlsEnabled("idle", { connected: false })).toEqual(ALL_DISABLED);
    expect(controlsEnabled("recording", { connected: true, busy: true })).toEqual(ALL_DISABLED);
  });
});
