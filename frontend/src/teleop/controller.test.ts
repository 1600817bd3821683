import { describe, expect, it } from "vitest";
import { INITIAL_TRACKING, decideInput, sameInput, trackPad } from "./controller";
import type { PadState } from "./gamepad";

const pad: PadState = { id: "Xbox pad", index: 0, mapping: "standard", axes: [0, -0.8, 0, 0], buttons: [0, 0, 0, 0, 1] };
const noKeys = [0, 0, 0, 0];

describe("trackPad", () => {
  it("remembers a pad while it is there", () => {
    expect(trackPad(INITIAL_TRACKING, pad, "idle")).toEqual({ lastPadId: "Xbox pad", lost: false });
  });

  it("counts a pad unplugged mid-take as lost, until it is back", () => {
    let t = trackPad(INITIAL_TRACKING, pad, "recording");
    t = trackPad(t, null, "recording");
    expect(t).toEqual({ lastPadId: "Xbox pad", lost: true });
    t = trackPad(t, null, "paused"); // the server paused the take
    expect(t.lost).toBe(true);
    t = trackPad(t, pad, "paused");
    expect(t).toEqual({ lastPadId: "Xbox pad", lost: false });
  });

  it("does not count an unplug outside a take, nor a take without a pad", () => {
    let t = trackPad(INITIAL_TRACKING, pad, "idle");
    t = trackPad(t, null, "idle");
    expect(t).toEqual(INITIAL_TRACKING);
    t = trackPad(t, null, "recording"); // a keyboard take
    expect(t.lost).toBe(false);
  });

  it("forgets the lost pad when the take ends", () => {
    let t = trackPad(trackPad(INITIAL_TRACKING, pad, "recording"), null, "recording");
    expect(t.lost).toBe(true);
    t = trackPad(t, null, "stopped");
    expect(t).toEqual(INITIAL_TRACKING);
  });
});

describe("decideInput", () => {
  it("sends the pad when one is connected", () => {
    expect(decideInput(pad, noKeys, { lastPadId: "Xbox pad", lost: false })).toEqual({
      axes: pad.axes,
      buttons: pad.buttons,
      source: "gamepad",
      connected: true,
      pad: "Xbox pad",
    });
  });

  it("sends the keyboard without a pad (zeros when no key is held)", () => {
    expect(decideInput(null, [0, -1, 0, 0], INITIAL_TRACKING)).toEqual({
      axes: [0, -1, 0, 0],
      buttons: [],
      source: "keyboard",
      connected: true,
      pad: "",
    });
    expect(decideInput(null, noKeys, INITIAL_TRACKING).axes).toEqual([0, 0, 0, 0]);
  });

  it("lets held keys take over from a pad", () => {
    expect(decideInput(pad, [1, 0, 0, 0], { lastPadId: "Xbox pad", lost: false }).source).toBe("keyboard");
  });

  it("sends connected:false and zero axes for a lost pad, even with keys held", () => {
    const input = decideInput(null, [0, -1, 0, 0], { lastPadId: "Xbox pad", lost: true });
    expect(input).toEqual({ axes: [0, 0, 0, 0], buttons: [], source: "gamepad", connected: false, pad: "Xbox pad" });
  });
});

describe("sameInput", () => {
  it("compares every field", () => {
    const a = decideInput(pad, noKeys, INITIAL_TRACKING);
    expect(sameInput(null, a)).toBe(false);
    expect(sameInput(a, { ...a, axes: [...a.axes] })).toBe(true);
    expect(sameInput(a, { ...a, axes: [0, -0.7, 0, 0] })).toBe(false);
    expect(sameInput(a, { ...a, connected: false })).toBe(false);
    expect(sameInput(a, { ...a, buttons: [0, 0, 0, 0, 0] })).toBe(false);
  });
});
