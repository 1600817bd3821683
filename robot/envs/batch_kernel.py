"""One control step of N dolly-in shots, compiled: the loop over robots that
`robot.envs.batch` runs, in machine code (numba) instead of the interpreter.

Each robot's step is the single env's arithmetic, line for line: `KinematicDynamics.step`,
`turret_camera_pose` and `PinholeCamera.to_camera`, `AnalyticFraming.measure` (the
subject clipped exactly at the near plane and the frame's edges), `ShotTracker.step` and
`ShotTracker.observation`. tests/robot/test_batched_env.py holds the two to float
tolerance over whole episodes of both tasks and every start spec.

Why compiled, not vectorised numpy: a step does about 150 small array operations, each
costing a microsecond or two of call overhead whatever N is, so vectorised numpy cost
as much at 8 robots as 8 single envs (and the exact clipping of a subject cut by the
frame, which most steps of an early policy need for some robot, as much again). The
compiled loop costs about a microsecond per robot and one call per step.

The state lives in two arrays so that a call passes few arguments: `state` (float64,
the columns below) and `counters` (int64: unseen steps, steps, outcome code).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Columns of the float state.
X, Y, YAW, SPEED, YAW_RATE, PAN, TILT, PAN_RATE, TILT_RATE = range(9)
VISIBLE, BOX_X0, BOX_Y0, BOX_X1, BOX_Y1 = range(9, 14)
"""The framing measured last: visible (0 or 1) and its box (zeros when unseen)."""
SEEN_X, SEEN_Y, SEEN_AREA, PREV_AREA = range(14, 18)
"""The last framing errors seen (`ShotTracker.last_seen`) and the previous step's area."""
PREV_ACTION = 18
"""The previous action's first column (throttle, steering, pan, tilt follow)."""
STATE_COLUMNS = PREV_ACTION + 4
# Columns of the integer counters.
LOST_STEPS, STEPS, OUTCOME = range(3)
COUNTER_COLUMNS = 3

# Outcome codes (0 while a shot goes on).
SUCCESS, SUBJECT_LOST, TOO_CLOSE, LEFT_ARENA, TIMEOUT = 1, 2, 3, 4, 5

# Entries of the parameter vector (`parameters` in robot.envs.batch builds it).
(
    P_DT,
    P_DRIVE_LAG,
    P_TURRET_LAG,
    P_PAN_LIMIT,
    P_TILT_LIMIT,
    P_MAX_SPEED,
    P_MAX_YAW_RATE,
    P_MAX_PAN_RATE,
    P_MAX_TILT_RATE,
    P_PAN_X,
    P_PAN_Y,
    P_PAN_Z,
    P_WHEEL_RADIUS,
    P_TILT_Z,
    P_LENS,
    P_NEAR,
    P_TAN_H,
    P_TAN_V,
    P_TARGET_AREA,
    P_TARGET_X,
    P_TARGET_Y,
    P_LOST_LIMIT,
    P_MIN_DISTANCE,
    P_ARENA,
    P_MAX_STEPS,
    P_W_AREA,
    P_W_CENTRE,
    P_W_STEER,
    P_W_CAM,
    P_W_SUCCESS,
    P_W_FAILURE,
) = range(31)
PARAMETER_COUNT = 31

FRAME_W = 120.0
FRAME_H = 80.0
FRAME_AREA = FRAME_W * FRAME_H
NEAR_MARGIN = 1e-6
"""`AnalyticFraming._clip_to_near_plane` clips a hair in front of the near plane."""
SIDE_EPS = 1e-9
"""Tolerance (frame units squared) of a point lying on a line: a face seen edge-on."""


@njit(cache=True)
def _piece_box(xs: np.ndarray, ys: np.ndarray, n: int, out: np.ndarray) -> bool:
    """The bounding box of (the convex hull of n projected points) clipped to the frame.

    `AnalyticFraming` builds the hull and clips it (Sutherland-Hodgman); the extremes of
    the clipped piece lie at its vertices, which are points inside the frame, crossings
    of hull edges with the frame's edges and frame corners inside the hull. Every hull
    edge joins two of the points and every such segment lies in the hull, so the
    crossings of all segments are the candidates; a frame corner is in the hull when it
    is on the inner side of every line through two points that has all points on one side.
    Writes x_min, y_min, x_max, y_max to `out`; False when the piece is empty.
    """
    x0, y0, x1, y1 = math.inf, math.inf, -math.inf, -math.inf
    px0, py0, px1, py1 = math.inf, math.inf, -math.inf, -math.inf
    for i in range(n):
        x, y = xs[i], ys[i]
        px0, py0, px1, py1 = min(px0, x), min(py0, y), max(px1, x), max(py1, y)
        if 0.0 <= x <= FRAME_W and 0.0 <= y <= FRAME_H:
            x0, y0, x1, y1 = min(x0, x), min(y0, y), max(x1, x), max(y1, y)
    for i in range(n):
        for j in range(i + 1, n):
            xa, ya, dx, dy = xs[i], ys[i], xs[j] - xs[i], ys[j] - ys[i]
            if dx != 0.0:
                for bound in (0.0, FRAME_W):
                    t = (bound - xa) / dx
                    if 0.0 <= t <= 1.0:
                        y = ya + t * dy
                        if 0.0 <= y <= FRAME_H:
                            x0, y0, x1, y1 = min(x0, bound), min(y0, y), max(x1, bound), max(y1, y)
            if dy != 0.0:
                for bound in (0.0, FRAME_H):
                    t = (bound - ya) / dy
                    if 0.0 <= t <= 1.0:
                        x = xa + t * dx
                        if 0.0 <= x <= FRAME_W:
                            x0, y0, x1, y1 = min(x0, x), min(y0, bound), max(x1, x), max(y1, bound)
    for corner in range(4):
        qx = 0.0 if corner % 2 == 0 else FRAME_W
        qy = 0.0 if corner < 2 else FRAME_H
        if not (px0 <= qx <= px1 and py0 <= qy <= py1):
            continue  # outside the points' bounding box, so outside their hull
        inside = True
        for i in range(n):
            for j in range(i + 1, n):
                xa, ya, dx, dy = xs[i], ys[i], xs[j] - xs[i], ys[j] - ys[i]
                left, right = True, True
                for k in range(n):
                    side = dx * (ys[k] - ya) - dy * (xs[k] - xa)
                    left = left and side >= -SIDE_EPS
                    right = right and side <= SIDE_EPS
                q_side = dx * (qy - ya) - dy * (qx - xa)
                if (left and not right and q_side < -SIDE_EPS) or (right and not left and q_side > SIDE_EPS):
                    inside = False
                    break
            if not inside:
                break
        if inside:
            x0, y0, x1, y1 = min(x0, qx), min(y0, qy), max(x1, qx), max(y1, qy)
    out[0], out[1], out[2], out[3] = x0, y0, x1, y1
    return x0 <= x1


@njit(cache=True)
def _measure(
    forward: np.ndarray,
    left: np.ndarray,
    up: np.ndarray,
    edges: np.ndarray,
    n_boxes: int,
    p: np.ndarray,
    box: np.ndarray,
    scratch: np.ndarray,
) -> bool:
    """`AnalyticFraming.measure` on one robot's corners, given in camera coordinates."""
    near, tan_h, tan_v = p[P_NEAR], p[P_TAN_H], p[P_TAN_V]
    n = forward.shape[0]
    f_min, f_max = forward.min(), forward.max()
    if f_max <= near:
        return False  # wholly behind the camera
    if f_min > near:
        x0, y0, x1, y1 = math.inf, math.inf, -math.inf, -math.inf
        for k in range(n):
            x = (FRAME_W / 2) * (1.0 + -left[k] / (forward[k] * tan_h))
            y = (FRAME_H / 2) * (1.0 - up[k] / (forward[k] * tan_v))
            x0, y0, x1, y1 = min(x0, x), min(y0, y), max(x1, x), max(y1, y)
        if x0 >= 0 and y0 >= 0 and x1 <= FRAME_W and y1 <= FRAME_H:
            box[0], box[1], box[2], box[3] = x0, y0, x1, y1
            return True  # the common case: the whole subject in frame
        if x1 <= 0 or y1 <= 0 or x0 >= FRAME_W or y0 >= FRAME_H:
            return False  # wholly beside the frame
    # Cut by the frame or by the near plane: each box clipped exactly.
    near_cut = near + NEAR_MARGIN
    xs, ys, piece = scratch[0], scratch[1], scratch[2]
    fx, fy, fz = scratch[3], scratch[4], scratch[5]
    u0, v0, u1, v1 = math.inf, math.inf, -math.inf, -math.inf
    for b in range(n_boxes):
        count = 0
        for k in range(8 * b, 8 * b + 8):
            if forward[k] >= near_cut:
                fx[count], fy[count], fz[count] = forward[k], left[k], up[k]
                count += 1
        if count < 8:  # some corners behind the near plane: add the edges' crossings of it
            for e in range(edges.shape[0]):
                a, c = 8 * b + edges[e, 0], 8 * b + edges[e, 1]
                fa, fc = forward[a], forward[c]
                if (fa < near_cut) != (fc < near_cut):
                    t = (near_cut - fa) / (fc - fa)
                    fx[count] = forward[a] + t * (forward[c] - forward[a])
                    fy[count] = left[a] + t * (left[c] - left[a])
                    fz[count] = up[a] + t * (up[c] - up[a])
                    count += 1
        if count < 3:
            continue
        for k in range(count):
            xs[k] = (FRAME_W / 2) * (1.0 + -fy[k] / (fx[k] * tan_h))
            ys[k] = (FRAME_H / 2) * (1.0 - fz[k] / (fx[k] * tan_v))
        if _piece_box(xs, ys, count, piece):
            u0, v0, u1, v1 = min(u0, piece[0]), min(v0, piece[1]), max(u1, piece[2]), max(v1, piece[3])
    # `framing_from_box`: clipped to the frame, empty means unseen.
    u0, u1 = min(max(u0, 0.0), FRAME_W), min(max(u1, 0.0), FRAME_W)
    v0, v1 = min(max(v0, 0.0), FRAME_H), min(max(v1, 0.0), FRAME_H)
    if u1 <= u0 or v1 <= v0:
        return False
    box[0], box[1], box[2], box[3] = u0, v0, u1, v1
    return True


@njit(cache=True)
def step_batch(
    actions: np.ndarray,
    state: np.ndarray,
    counters: np.ndarray,
    corners: np.ndarray,
    edges: np.ndarray,
    p: np.ndarray,
    obs_low: np.ndarray,
    obs_high: np.ndarray,
    full_control: bool,
    observations: np.ndarray,
    rewards: np.ndarray,
    terms: np.ndarray,
) -> None:
    """Advance every robot one step under `actions` (validated, clipped to [-1, 1]),
    writing its observation, reward and signed reward terms (REWARD_FEATURES order)."""
    n_corners = corners.shape[0]
    n_boxes = n_corners // 8
    forward, left, up = np.empty(n_corners), np.empty(n_corners), np.empty(n_corners)
    scratch = np.empty((6, 8 + 12))
    box = np.empty(4)
    dt, lag, turret_lag = p[P_DT], p[P_DRIVE_LAG], p[P_TURRET_LAG]
    target_area, target_x, target_y = p[P_TARGET_AREA], p[P_TARGET_X], p[P_TARGET_Y]
    action_size = actions.shape[1]
    for i in range(actions.shape[0]):
        s = state[i]
        # -- KinematicDynamics.step ----------------------------------------------------
        speed_cmd = actions[i, 0] * p[P_MAX_SPEED]
        yaw_rate_cmd = actions[i, 1] * p[P_MAX_YAW_RATE]
        pan_cmd = actions[i, 2] * p[P_MAX_PAN_RATE] if full_control else 0.0
        tilt_cmd = actions[i, 3] * p[P_MAX_TILT_RATE] if full_control else 0.0
        speed = s[SPEED] + lag * (speed_cmd - s[SPEED])
        yaw_rate = s[YAW_RATE] + lag * (yaw_rate_cmd - s[YAW_RATE])
        mean_speed = 0.5 * (s[SPEED] + speed)
        mean_yaw_rate = 0.5 * (s[YAW_RATE] + yaw_rate)
        heading = s[YAW] + 0.5 * mean_yaw_rate * dt
        yaw = s[YAW] + mean_yaw_rate * dt
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        s[X] = s[X] + mean_speed * math.cos(heading) * dt
        s[Y] = s[Y] + mean_speed * math.sin(heading) * dt
        s[YAW], s[SPEED], s[YAW_RATE] = yaw, speed, yaw_rate
        s[PAN_RATE] += turret_lag * (pan_cmd - s[PAN_RATE])
        s[TILT_RATE] += turret_lag * (tilt_cmd - s[TILT_RATE])
        pan_free = s[PAN] + s[PAN_RATE] * dt
        tilt_free = s[TILT] + s[TILT_RATE] * dt
        pan = min(max(pan_free, -p[P_PAN_LIMIT]), p[P_PAN_LIMIT])
        tilt = min(max(tilt_free, -p[P_TILT_LIMIT]), p[P_TILT_LIMIT])
        if pan != pan_free:
            s[PAN_RATE] = 0.0  # at the end stop
        if tilt != tilt_free:
            s[TILT_RATE] = 0.0
        s[PAN], s[TILT] = pan, tilt

        # -- turret_camera_pose and PinholeCamera.to_camera -----------------------------
        heading = yaw + pan
        cos_h, sin_h = math.cos(heading), math.sin(heading)
        cos_t, sin_t = math.cos(tilt), math.sin(tilt)
        cos_y, sin_y = math.cos(yaw), math.sin(yaw)
        pan_x = s[X] + cos_y * p[P_PAN_X] - sin_y * p[P_PAN_Y]
        pan_y = s[Y] + sin_y * p[P_PAN_X] + cos_y * p[P_PAN_Y]
        lens = p[P_LENS]
        cam_x = pan_x + lens * cos_t * cos_h
        cam_y = pan_y + lens * cos_t * sin_h
        cam_z = p[P_WHEEL_RADIUS] + p[P_PAN_Z] + p[P_TILT_Z] + lens * sin_t
        # The rotation's columns: forward (ct ch, ct sh, st), left (-sh, ch, 0), up (-st ch, -st sh, ct).
        for k in range(n_corners):
            dx, dy, dz = corners[k, 0] - cam_x, corners[k, 1] - cam_y, corners[k, 2] - cam_z
            forward[k] = dx * (cos_t * cos_h) + dy * (cos_t * sin_h) + dz * sin_t
            left[k] = dx * -sin_h + dy * cos_h + dz * 0.0
            up[k] = dx * (-sin_t * cos_h) + dy * (-sin_t * sin_h) + dz * cos_t

        # -- AnalyticFraming.measure ----------------------------------------------------
        visible = _measure(forward, left, up, edges, n_boxes, p, box, scratch)
        if not visible:
            box[0] = box[1] = box[2] = box[3] = 0.0
        s[VISIBLE] = 1.0 if visible else 0.0
        s[BOX_X0], s[BOX_Y0], s[BOX_X1], s[BOX_Y1] = box[0], box[1], box[2], box[3]

        # -- ShotTracker.step -----------------------------------------------------------
        c = counters[i]
        c[STEPS] += 1
        area = 0.0
        if visible:
            area = 100.0 * (box[2] - box[0]) * (box[3] - box[1]) / FRAME_AREA
            s[SEEN_X] = (0.5 * (box[0] + box[2]) - target_x) / target_x
            s[SEEN_Y] = (0.5 * (box[1] + box[3]) - target_y) / target_y
            s[SEEN_AREA] = area / target_area - 1.0
            c[LOST_STEPS] = 0
        else:
            c[LOST_STEPS] += 1
        area_change = area - s[PREV_AREA]
        s[PREV_AREA] = area
        outcome = 0
        if visible and area >= target_area:
            outcome = SUCCESS
        elif c[LOST_STEPS] > p[P_LOST_LIMIT]:
            outcome = SUBJECT_LOST
        elif math.hypot(s[X], s[Y]) < p[P_MIN_DISTANCE]:
            outcome = TOO_CLOSE
        elif abs(s[X]) > p[P_ARENA] or abs(s[Y]) > p[P_ARENA]:
            outcome = LEFT_ARENA
        elif c[STEPS] >= p[P_MAX_STEPS]:
            outcome = TIMEOUT
        c[OUTCOME] = outcome
        centre = 1.0
        if visible:
            ex, ey = s[SEEN_X], s[SEEN_Y]
            centre = min(1.0, math.sqrt(ex * ex + ey * ey))
        steer_change = actions[i, 1] - s[PREV_ACTION + 1]
        pan_change = actions[i, 2] - s[PREV_ACTION + 2] if full_control else 0.0
        tilt_change = actions[i, 3] - s[PREV_ACTION + 3] if full_control else 0.0
        t = terms[i]
        t[0] = p[P_W_AREA] * area_change
        t[1] = p[P_W_CENTRE] * centre
        t[2] = p[P_W_STEER] * (steer_change * steer_change)
        t[3] = p[P_W_CAM] * (pan_change * pan_change + tilt_change * tilt_change)
        t[4] = p[P_W_SUCCESS] * (1.0 if outcome == SUCCESS else 0.0)
        t[5] = p[P_W_FAILURE] * (1.0 if SUBJECT_LOST <= outcome <= LEFT_ARENA else 0.0)
        rewards[i] = t[0] + t[1] + t[2] + t[3] + t[4] + t[5]  # the single env's order
        for a in range(action_size):
            s[PREV_ACTION + a] = actions[i, a]
        write_observation(s, p, obs_low, obs_high, full_control, action_size, observations[i])


@njit(cache=True)
def write_observation(
    s: np.ndarray,
    p: np.ndarray,
    obs_low: np.ndarray,
    obs_high: np.ndarray,
    full_control: bool,
    action_size: int,
    out: np.ndarray,
) -> None:
    """`ShotTracker.observation` of one robot, float32 and clipped to the bounds."""
    out[0] = s[SEEN_X]
    out[1] = s[SEEN_Y]
    out[2] = s[SEEN_AREA]
    out[3] = s[VISIBLE]
    out[4] = s[SPEED] / p[P_MAX_SPEED]
    out[5] = s[YAW_RATE] / p[P_MAX_YAW_RATE]
    column = 6
    if full_control:
        out[6] = s[PAN] / p[P_PAN_LIMIT]
        out[7] = s[TILT] / p[P_TILT_LIMIT]
        column = 8
    for a in range(action_size):
        out[column + a] = s[PREV_ACTION + a]
    for k in range(out.shape[0]):
        out[k] = min(max(out[k], obs_low[k]), obs_high[k])


@njit(cache=True)
def write_observations(
    state: np.ndarray,
    p: np.ndarray,
    obs_low: np.ndarray,
    obs_high: np.ndarray,
    full_control: bool,
    action_size: int,
    out: np.ndarray,
) -> None:
    for i in range(state.shape[0]):
        write_observation(state[i], p, obs_low, obs_high, full_control, action_size, out[i])
