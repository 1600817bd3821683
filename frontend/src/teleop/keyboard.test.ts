import { describe, expect, it } from "vitest";
import { type DriveKey, HeldDriveKeys, driveKeyOf, isEditableTarget, keysToAxes } from "./keyboard";

describe("keysToAxes", () => {
  it("is all zero with nothing held (release → zero)", () => {
    expect(keysToAxes([])).toEqual([0, 0, 0, 0]);
  });

  it("maps W/S to throttle on axis 1 (W forward = stick up = -1)", () => {
    expect(keysToAxes(["KeyW"])).toEqual([0, -1, 0, 0]);
    expect(keysToAxes(["KeyS"])).toEqual([0, 1, 0, 0]);
  });

  it("maps A/D to steering on axis 0 (A left = -1)", () => {
    expect(keysToAxes(["KeyA"])).toEqual([-1, 0, 0, 0]);
    expect(keysToAxes(["KeyD"])).toEqual([1, 0, 0, 0]);
  });

  it("maps the arrows to pan (axis 2) and tilt (axis 3)", () => {
    expect(keysToAxes(["ArrowLeft"])).toEqual([0, 0, -1, 0]);
    expect(keysToAxes(["ArrowRight"])).toEqual([0, 0, 1, 0]);
    expect(keysToAxes(["ArrowUp"])).toEqual([0, 0, 0, -1]);
    expect(keysToAxes(["ArrowDown"])).toEqual([0, 0, 0, 1]);
  });

  it("combines keys on different axes", () => {
    expect(keysToAxes(["KeyW", "KeyA", "ArrowRight", "ArrowUp"])).toEqual([-1, -1, 1, -1]);
  });

  it("cancels opposite keys to exactly 0 (not -0)", () => {
    const axes = keysToAxes(["KeyW", "KeyS", "KeyA", "KeyD", "ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown"]);
    expect(axes).toEqual([0, 0, 0, 0]);
    axes.forEach((a) => expect(Object.is(a, -0)).toBe(false));
  });

  it("counts a key once however often it is listed", () => {
    expect(keysToAxes(["KeyW", "KeyW"] as DriveKey[])).toEqual([0, -1, 0, 0]);
  });

  it("simulates press and release", () => {
    const held = new Set<DriveKey>();
    held.add("KeyW");
    expect(keysToAxes(held)[1]).toBe(-1);
    held.add("KeyD");
    expect(keysToAxes(held)).toEqual([1, -1, 0, 0]);
    held.delete("KeyW");
    expect(keysToAxes(held)).toEqual([1, 0, 0, 0]);
    held.delete("KeyD");
    expect(keysToAxes(held)).toEqual([0, 0, 0, 0]);
  });
});

describe("driveKeyOf", () => {
  it("uses the physical code", () => {
    expect(driveKeyOf({ code: "KeyW", key: "z" })).toBe("KeyW");
    expect(driveKeyOf({ code: "ArrowUp", key: "ArrowUp" })).toBe("ArrowUp");
  });

  it("falls back to key when code is missing, case-insensitively", () => {
    expect(driveKeyOf({ key: "W" })).toBe("KeyW");
    expect(driveKeyOf({ code: "", key: "d" })).toBe("KeyD");
    expect(driveKeyOf({ key: "ArrowLeft" })).toBe("ArrowLeft");
  });

  it("ignores other keys", () => {
    expect(driveKeyOf({ code: "KeyQ", key: "q" })).toBeNull();
    expect(driveKeyOf({ code: "Space", key: " " })).toBeNull();
    expect(driveKeyOf({})).toBeNull();
  });
});

describe("isEditableTarget", () => {
  it("is true for text fields, false for checkboxes, buttons and the page", () => {
    expect(isEditableTarget({ tagName: "INPUT", type: "text" } as unknown as EventTarget)).toBe(true);
    expect(isEditableTarget({ tagName: "INPUT", type: "number" } as unknown as EventTarget)).toBe(true);
    expect(isEditableTarget({ tagName: "TEXTAREA" } as unknown as EventTarget)).toBe(true);
    expect(isEditableTarget({ tagName: "SELECT" } as unknown as EventTarget)).toBe(true);
    expect(isEditableTarget({ tagName: "DIV", isContentEditable: true } as unknown as EventTarget)).toBe(true);
    expect(isEditableTarget({ tagName: "INPUT", type: "checkbox" } as unknown as EventTarget)).toBe(false);
    expect(isEditableTarget({ tagName: "BUTTON" } as unknown as EventTarget)).toBe(false);
    expect(isEditableTarget({ tagName: "BODY" } as unknown as EventTarget)).toBe(false);
    expect(isEditableTarget(null)).toBe(false);
  });
});

/** A key event as the browser dispatches it (node has no KeyboardEvent). */
function keyEvent(type: "keydown" | "keyup", code: string, extra: Record<string, unknown> = {}): Event {
  return Object.assign(new Event(type, { cancelable: true }), { code, key: "", ...extra });
}

function pageKeys(accepts?: () => boolean) {
  const sources = { window: new EventTarget(), document: new EventTarget() };
  const changes: number[][] = [];
  const keys: HeldDriveKeys = new HeldDriveKeys({ onChange: () => changes.push(keys.axes()), accepts, sources: () => sources });
  keys.attach();
  return { keys, changes, ...sources };
}

describe("HeldDriveKeys (capture's and the takeover's keyboard)", () => {
  it("drives with the page's key events, each change at once, and lets go on keyup", () => {
    const { keys, changes, window } = pageKeys();
    const w = keyEvent("keydown", "KeyW");
    window.dispatchEvent(w);
    expect(w.defaultPrevented).toBe(true); // an arrow would scroll the page
    window.dispatchEvent(keyEvent("keydown", "ArrowRight"));
    expect(keys.axes()).toEqual([0, -1, 1, 0]);
    window.dispatchEvent(keyEvent("keyup", "KeyW"));
    window.dispatchEvent(keyEvent("keyup", "KeyQ")); // not a drive key: nothing changes
    expect(changes).toEqual([
      [0, -1, 0, 0],
      [0, -1, 1, 0],
      [0, 0, 1, 0],
    ]);
    expect(keys.anyHeld).toBe(true);
  });

  it("never drives from a shortcut or from typing into a field", () => {
    const { keys, changes, window } = pageKeys();
    for (const modifier of ["ctrlKey", "metaKey", "altKey"]) window.dispatchEvent(keyEvent("keydown", "KeyW", { [modifier]: true }));
    const typed = keyEvent("keydown", "KeyS");
    Object.defineProperty(typed, "target", { value: { tagName: "INPUT", type: "text" } });
    window.dispatchEvent(typed);
    expect(typed.defaultPrevented).toBe(false); // the letter reaches the field
    expect(keys.anyHeld).toBe(false);
    expect(changes).toEqual([]);
  });

  it("lets go of every key when the window loses focus or the tab is hidden", () => {
    const { keys, changes, window, document } = pageKeys();
    window.dispatchEvent(keyEvent("keydown", "KeyW"));
    window.dispatchEvent(new Event("blur"));
    expect(keys.axes()).toEqual([0, 0, 0, 0]);
    window.dispatchEvent(keyEvent("keydown", "KeyA"));
    document.dispatchEvent(new Event("visibilitychange"));
    expect(changes).toEqual([[0, -1, 0, 0], [0, 0, 0, 0], [-1, 0, 0, 0], [0, 0, 0, 0]]);
    document.dispatchEvent(new Event("visibilitychange")); // nothing held: no change
    expect(changes).toHaveLength(4);
  });

  it("drives only while the page accepts keys, and hears nothing once detached", () => {
    let accepting = false;
    const { keys, changes, window } = pageKeys(() => accepting);
    window.dispatchEvent(keyEvent("keydown", "KeyW"));
    expect(keys.anyHeld).toBe(false); // capture's keys, on another page
    accepting = true;
    window.dispatchEvent(keyEvent("keydown", "KeyW"));
    keys.detach();
    expect(keys.anyHeld).toBe(false);
    window.dispatchEvent(keyEvent("keydown", "KeyD"));
    window.dispatchEvent(new Event("blur"));
    expect(changes).toEqual([[0, -1, 0, 0]]); // the detach itself calls nobody: the caller is stopping
  });
});
