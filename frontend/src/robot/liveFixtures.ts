// Test data of the live feed's unit tests (imported by *.test.ts only, never by the app).
import type { LiveSample } from "./liveMessages";

/** A step sample as the server sends it: near the shot, the subject in frame. */
export const SAMPLE: LiveSample = { t: 1.4, x: 58.5, y: 41, area: 7.5, visible: true, pose_x: -2.1, pose_y: 0.3, yaw: 0.1, pan: 0, tilt: 0, reward: 0.4 };
