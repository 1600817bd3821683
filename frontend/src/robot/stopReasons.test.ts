import { describe, expect, it } from "vitest";
import { stopHelp } from "./stopReasons";

describe("stopHelp", () => {
  it("says what a watchdog stop means and what to do", () => {
    const help = stopHelp("watchdog") ?? "";
    expect(help).toContain("too busy");
    expect(help).toContain("untick “realtime”");
    expect(help).toContain("training job");
  });

  it("explains every stopping safety event and nothing else", () => {
    for (const reason of ["estop", "watchdog", "subject_lost", "studio_lost", "max_time"]) {
      expect(stopHelp(reason)).not.toBeNull();
    }
    expect(stopHelp("")).toBeNull();
    expect(stopHelp("clamped")).toBeNull(); // not a stop: the command was still sent
  });
});
