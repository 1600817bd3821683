import { describe, expect, it } from "vitest";
import {
  type PadLike,
  applyDeadzone,
  axisDisplay,
  deadmanHeld,
  formatAxes,
  normalisePad,
  pickPad,
  readGamepad,
} from "./gamepad";

function pad(id: string, index: number, extra: Partial<PadLike> = {}): PadLike {
  return {
    id,
    index,
    connected: true,
    mapping: "standard",
    axes: [0, 0, 0, 0],
    buttons: Array.from({ length: 17 }, () => ({ value: 0, pressed: false })),
    ...extra,
  };
}

describe("pickPad", () => {
  it("picks the first non-null pad", () => {
    const a = pad("A", 1);
    const b = pad("B", 2);
    expect(pickPad([null, a, b])).toBe(a);
  });

  it("skips pads that report connected=false", () => {
    const gone = pad("gone", 0, { connected: false });
    const b = pad("B", 1);
    expect(pickPad([gone, b])).toBe(b);
  });

  it("is null for nothing connected", () => {
    expect(pickPad([null, null, null, null])).toBeNull();
    expect(pickPad([])).toBeNull();
    expect(pickPad(null)).toBeNull();
  });
});

describe("normalisePad", () => {
  it("clamps axes into [-1, 1] and zeroes NaN", () => {
    const state = normalisePad(pad("X", 0, { axes: [1.2, -1.5, Number.NaN, 0.25] }));
    expect(state.axes).toEqual([1, -1, 0, 0.25]);
  });

  it("turns buttons into values 0..1, a pressed digital button reading 1", () => {
    const buttons = Array.from({ length: 17 }, () => ({ value: 0, pressed: false }));
    buttons[4] = { value: 0, pressed: true }; // digital LB: value 0 but pressed
    buttons[6] = { value: 0.4, pressed: false }; // an analogue trigger half in
    buttons[7] = { value: 1.3, pressed: true }; // a driver over-reporting
    const state = normalisePad(pad("X", 0, { buttons }));
    expect(state.buttons[4]).toBe(1);
    expect(state.buttons[6]).toBe(0.4);
    expect(state.buttons[7]).toBe(1);
    expect(state.buttons.every((b) => b >= 0 && b <= 1)).toBe(true);
  });

  it("keeps at most 16 axes and 32 buttons (the protocol's limits)", () => {
    const state = normalisePad(
      pad("X", 0, {
        axes: Array.from({ length: 20 }, () => 0.5),
        buttons: Array.from({ length: 40 }, () => ({ value: 1, pressed: true })),
      }),
    );
    expect(state.axes).toHaveLength(16);
    expect(state.buttons).toHaveLength(32);
  });

  it("keeps the id, index and mapping", () => {
    const state = normalisePad(pad("Xbox Wireless Controller", 2, { mapping: "" }));
    expect(state).toMatchObject({ id: "Xbox Wireless Controller", index: 2, mapping: "" });
  });
});

describe("readGamepad", () => {
  it("reads the first pad from navigator.getGamepads()", () => {
    const nav = { getGamepads: () => [null, pad("P", 1, { axes: [0, -1, 0, 0] })] };
    expect(readGamepad(nav)?.axes).toEqual([0, -1, 0, 0]);
  });

  it("is null without the API or when it throws", () => {
    expect(readGamepad({})).toBeNull();
    expect(
      readGamepad({
        getGamepads: () => {
          throw new Error("not allowed");
        },
      }),
    ).toBeNull();
  });
});

describe("deadman and deadzone", () => {
  it("holds the dead-man with LB or RB above 0.5", () => {
    const buttons = new Array<number>(17).fill(0);
    expect(deadmanHeld(buttons)).toBe(false);
    buttons[4] = 1;
    expect(deadmanHeld(buttons)).toBe(true);
    buttons[4] = 0;
    buttons[5] = 0.6;
    expect(deadmanHeld(buttons)).toBe(true);
    buttons[5] = 0.5;
    expect(deadmanHeld(buttons)).toBe(false);
    expect(deadmanHeld([])).toBe(false);
  });

  it("applies the server's deadzone: 0 inside, rescaled from 0 outside", () => {
    expect(applyDeadzone(0.1, 0.12)).toBe(0);
    expect(applyDeadzone(-0.12, 0.12)).toBe(0);
    expect(applyDeadzone(1, 0.12)).toBeCloseTo(1);
    expect(applyDeadzone(-1, 0.12)).toBeCloseTo(-1);
    expect(applyDeadzone(0.56, 0.12)).toBeCloseTo(0.5);
    expect(applyDeadzone(1.5, 0.12)).toBeCloseTo(1);
  });

  it("describes an axis for display", () => {
    expect(axisDisplay(0.05)).toEqual({ raw: 0.05, effective: 0, inDeadzone: true });
    const shown = axisDisplay(-0.56);
    expect(shown.inDeadzone).toBe(false);
    expect(shown.effective).toBeCloseTo(-0.5);
  });
});

describe("formatAxes", () => {
  it("prints four axes with two decimals", () => {
    expect(formatAxes([0, -1, 0, 0])).toBe("axes 0.00 -1.00 0.00 0.00");
    expect(formatAxes([0.123, -0.004])).toBe("axes 0.12 0.00 0.00 0.00");
  });
});
