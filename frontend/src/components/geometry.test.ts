import { describe, expect, it } from "vitest";
import { SUBJECT_ASPECT, TARGET_BOX, indexAt, scale, sketchBounds, squareBounds, subjectBox, subjectMoves, subjectPath } from "./geometry";

describe("subjectBox", () => {
  it("covers `area` percent of the 120 x 80 frame, centred, with the subject's aspect", () => {
    const box = subjectBox(60, 40, 10);
    expect(box.width * box.height).toBeCloseTo(960);
    expect(box.width / box.height).toBeCloseTo(SUBJECT_ASPECT);
    expect(box.left + box.width / 2).toBeCloseTo(60);
    expect(box.top + box.height / 2).toBeCloseTo(40);
  });

  it("is empty for zero (or negative) area", () => {
    expect(subjectBox(10, 10, 0).width).toBe(0);
    expect(subjectBox(10, 10, -3).height).toBe(0);
  });

  it("puts the target box at (60, 40) with area 10%", () => {
    expect(TARGET_BOX.left + TARGET_BOX.width / 2).toBeCloseTo(60);
    expect((TARGET_BOX.width * TARGET_BOX.height) / 9600).toBeCloseTo(0.1);
  });
});

describe("scale, squareBounds, indexAt", () => {
  it("scales and flips", () => {
    expect(scale(5, 0, 10, 0, 100)).toBe(50);
    expect(scale(0, 0, 10, 100, 0)).toBe(100);
    expect(scale(3, 3, 3, 0, 10)).toBe(5);
  });

  it("squares the bounds around the points, skipping nulls", () => {
    const b = squareBounds([0, 4, null], [0, 1, 7], 0);
    expect(b).toEqual({ minX: 0, maxX: 4, minY: -1.5, maxY: 2.5 });
    expect(squareBounds([], [])).toEqual({ minX: -1, maxX: 1, minY: -1, maxY: 1 });
  });

  it("finds the last sample at or before t", () => {
    const times = [0.1, 0.2, 0.3];
    expect(indexAt(times, 0)).toBe(-1);
    expect(indexAt(times, 0.1)).toBe(0);
    expect(indexAt(times, 0.25)).toBe(1);
    expect(indexAt(times, 9)).toBe(2);
  });
});

describe("the top-down sketch's subject", () => {
  // A follow: the robot trails a subject walking along +x from (-7.5, 0).
  const follow = {
    robot_x: [-9, -8.5, -8],
    robot_y: [1, 1, 1],
    subject_x: [-7.5, -7, -6.5],
    subject_y: [0, 0, 0],
  };

  it("stands where the demo had it at each step, not at the origin", () => {
    expect(subjectPath(follow)).toEqual([
      { x: -7.5, y: 0 },
      { x: -7, y: 0 },
      { x: -6.5, y: 0 },
    ]);
    expect(subjectMoves(subjectPath(follow))).toBe(true);
  });

  it("is in the picture with the robot's path, wherever they are", () => {
    const bounds = sketchBounds(follow);
    for (const x of [...follow.robot_x, ...follow.subject_x]) expect(x > bounds.minX && x < bounds.maxX).toBe(true);
    expect(bounds.maxX).toBeLessThan(0); // the origin, where nobody is, is not drawn in
  });

  it("stands at the origin in demos recorded before the subject could move", () => {
    const older = { robot_x: [-2, -1], robot_y: [0, 0], subject_x: [null, null], subject_y: [null, null] };
    expect(subjectPath(older)).toEqual([
      { x: 0, y: 0 },
      { x: 0, y: 0 },
    ]);
    expect(subjectMoves(subjectPath(older))).toBe(false);
    expect(sketchBounds(older).maxX).toBeGreaterThan(0);
    expect(sketchBounds({ robot_x: [], robot_y: [], subject_x: [], subject_y: [] })).toEqual({ minX: -0.6, maxX: 0.6, minY: -0.6, maxY: 0.6 });
  });
});
