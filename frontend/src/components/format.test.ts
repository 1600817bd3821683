import { describe, expect, it } from "vitest";
import {
  areaErrorText,
  framingText,
  jerkText,
  pctText,
  returnText,
  xErrorText,
  xOffsetPct,
  yErrorText,
  yOffsetPct,
} from "./format";

describe("framing as percentages of the frame", () => {
  it("puts the centre of the 120 x 80 frame at 0% and its edges at 50%", () => {
    expect(xOffsetPct(60)).toBe(0);
    expect(yOffsetPct(40)).toBe(0);
    expect(xOffsetPct(120)).toBe(50); // the right edge
    expect(xOffsetPct(0)).toBe(-50); // the left edge
    expect(yOffsetPct(80)).toBe(50); // the bottom edge: y runs down
    expect(xOffsetPct(72)).toBeCloseTo(10); // 12 frame units: a tenth of the width
    expect(yOffsetPct(32)).toBeCloseTo(-10); // 8 frame units above centre: a tenth of the height
  });

  it("writes a share rounded, and a value that rounds to zero as 0%", () => {
    expect(pctText(12.345, 1)).toBe("12.3%");
    expect(pctText(-0.2)).toBe("0%");
    expect(pctText(Number.NaN)).toBe("—");
  });

  it("says where the subject is in words", () => {
    expect(framingText(63.6, 30.4, 2.04)).toBe("3% right, 12% above, 2.0% of the frame");
    expect(framingText(60.2, 40, 10)).toBe("centred, centred, 10.0% of the frame");
    expect(framingText(null, 40, 10)).toBe("out of frame");
  });

  it("reads the final errors in frame units as shares of the width, the height and the frame", () => {
    expect(xErrorText(6)).toBe("5.0%"); // 6 of 120
    expect(yErrorText(6)).toBe("7.5%"); // 6 of 80
    expect(areaErrorText(0.82)).toBe("0.8%"); // area is in percent points already
    expect(xErrorText(null)).toBe("—");
  });
});

describe("jerkText", () => {
  it("shows jerk in thousands and millions instead of exponents", () => {
    expect(jerkText(19_900)).toBe("19.9k");
    expect(jerkText(1.99e4)).not.toContain("e");
    expect(jerkText(1_234)).toBe("1.23k");
    expect(jerkText(250_000)).toBe("250k");
    expect(jerkText(1_200_000)).toBe("1.20M");
    expect(jerkText(512)).toBe("512");
    expect(jerkText(42.3)).toBe("42.3");
    expect(jerkText(undefined)).toBe("—");
  });
});

describe("returnText", () => {
  it("sets a return beside the expert's, for scale, when there is one", () => {
    expect(returnText(-74.6, 14.63)).toBe("-74.6 (expert 14.6)");
    expect(returnText(14.2, null)).toBe("14.2");
    expect(returnText(null, 14.6)).toBe("—");
  });
});
