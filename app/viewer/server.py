"""The 3D view, with viser: the stage, demos as paths, and the robot during teleop.

- the scene: floor grid, the subject (its boxes), the start positions P1..P5, the arena;
- selected demos and rollouts: the robot's path on the floor with heading arrows every
  second, as in the paper's trajectory figure (`show_demos`);
- during teleop: the robot and its camera frustum, following the session (`follow`).

viser serves its own web client on its own port; the studio's 3D page embeds it. The
filmmaker sees a clean viewer: a short "how to look around" note and a Reset view button,
no share button or logo. viser's developer controls (the server's websocket URL, Dev
Settings, the scene tree) wait behind its "Configuration & diagnostics" button, as viser
shows them once an app has a GUI of its own; `dev_panel=True` (`DOLLY_VIEWER_DEV_PANEL=1`)
shows them at once instead, as viser does by default.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from robot.config import TaskConfig
from robot.starts import START_POSITIONS, pose_on_arc

if TYPE_CHECKING:
    from app.library.demo_files import Demonstration
    from app.models import Demo
    from app.teleop.session import TeleopSession

PATH_COLOURS = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)
"""Matplotlib's tab10: one colour per demo, cycling."""
SUBJECT_COLOUR = (219, 56, 26)
ARROW_EVERY_S = 1.0
FOLLOW_HZ = 15.0
"""The robot's pose is pushed to the 3D view at most this often during teleop."""
INITIAL_CAMERA = ((0.0, -13.0, 7.5), (0.0, -3.5, 0.0))
"""Where the view looks from and at: behind the start arc, as the paper's trajectory figure."""
VIEWER_HELP = """\
Drag to turn the view, right-drag to move it, scroll to zoom.

The subject stands in the middle, the start positions P1 to P5 on the arc before it.
Demos and rollouts are drawn as the robot's path on the floor, with an arrow for its
heading every second.
"""


def _wxyz_from_matrix(rotation: np.ndarray) -> tuple[float, float, float, float]:
    import viser.transforms as tf

    return tuple(float(v) for v in tf.SO3.from_matrix(rotation).wxyz)  # type: ignore[return-value]


def _yaw_wxyz(yaw: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


class StudioViewer:
    def __init__(
        self, host: str = "127.0.0.1", port: int = 8080, config: TaskConfig | None = None, dev_panel: bool = False
    ) -> None:
        import viser

        self.config = config or TaskConfig()
        self.server = viser.ViserServer(host=host, port=port, label="Dolly Studio", verbose=False)
        self.host, self.port = host, self.server.get_port()
        self.demo_ids: list[int] = []
        self._demo_nodes: list[Any] = []
        self._lock = threading.Lock()
        self._last_follow = 0.0
        self._robot: Any = None
        self._frustum: Any = None
        self._build_stage()
        if not dev_panel:
            self._build_filmmaker_panel()

    def _build_filmmaker_panel(self) -> None:
        """The panel a filmmaker sees: how to look around, and a way back to the first view.
        A GUI of the app's own is also what makes viser fold its developer controls away
        (behind its settings button)."""
        gui = self.server.gui
        gui.configure_theme(show_share_button=False, show_logo=False)
        gui.add_markdown(VIEWER_HELP)
        reset = gui.add_button("Reset view", hint="Look at the stage from behind the start positions again")

        @reset.on_click
        def _(event: Any) -> None:
            if event.client is not None:
                event.client.camera.position, event.client.camera.look_at = INITIAL_CAMERA

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def _build_stage(self) -> None:
        scene = self.server.scene
        cfg = self.config
        half = cfg.arena_half_size_m
        scene.set_up_direction("+z")
        scene.add_grid("/stage/floor", width=2 * half, height=2 * half, cell_size=0.5, section_size=1.0)
        for index, box in enumerate(cfg.subject.boxes):
            scene.add_box(
                f"/stage/subject/part{index}",
                color=SUBJECT_COLOUR,
                dimensions=2 * np.asarray(box.half_extents_m),
                position=box.centre_m,
            )
        scene.add_label("/stage/subject/label", "subject", position=(0.0, 0.0, 1.9))
        corners = np.array([(-half, -half, 0.01), (half, -half, 0.01), (half, half, 0.01), (-half, half, 0.01)])
        edges = np.stack([corners, np.roll(corners, -1, axis=0)], axis=1)
        scene.add_line_segments("/stage/arena", points=edges, colors=(90, 90, 90), thickness=0.04)
        for name, bearing in zip(START_POSITIONS, cfg.starts.bearings_deg, strict=True):
            x, y, _ = pose_on_arc(math.radians(bearing), cfg.starts.arc_radius_m, 0.0)
            scene.add_icosphere(f"/stage/starts/{name}", radius=0.12, color=(30, 30, 30), position=(x, y, 0.12))
            scene.add_label(f"/stage/starts/{name}/label", name, position=(x, y - 0.3, 0.3))
        self.server.initial_camera.position, self.server.initial_camera.look_at = INITIAL_CAMERA

    # -- demos ---------------------------------------------------------------------------
    def show_demos(self, demos: Sequence[tuple[Demo, Demonstration]]) -> None:
        """Replace the drawn paths with these demos' (robot path and heading arrows)."""
        with self._lock:
            for node in self._demo_nodes:
                node.remove()
            self._demo_nodes = []
            self.demo_ids = []
            for index, (demo, take) in enumerate(demos):
                colour = PATH_COLOURS[index % len(PATH_COLOURS)]
                poses = np.array(
                    [(i["robot"]["x"], i["robot"]["y"], i["robot"]["yaw"]) for i in take.infos if "robot" in i]
                )
                if len(poses) < 2:
                    continue
                self._demo_nodes += self._draw_path(f"/demos/{demo.id}", poses, colour, f"demo {demo.id}")
                assert demo.id is not None
                self.demo_ids.append(demo.id)

    def show_rollouts(self, label: str, traces: Sequence[Any]) -> None:
        """Replace the drawn paths with a policy's rollouts (robot path and heading arrows)."""
        with self._lock:
            for node in self._demo_nodes:
                node.remove()
            self._demo_nodes = []
            self.demo_ids = []
            for index, trace in enumerate(traces):
                poses = np.array([(i["robot"]["x"], i["robot"]["y"], i["robot"]["yaw"]) for i in trace.infos])
                colour = PATH_COLOURS[index % len(PATH_COLOURS)]
                self._demo_nodes += self._draw_path(f"/rollouts/{index}", poses, colour, f"{label} #{index + 1}")

    def _draw_path(self, name: str, poses: np.ndarray, colour: tuple[int, int, int], label: str) -> list[Any]:
        scene = self.server.scene
        points = np.column_stack([poses[:, :2], np.full(len(poses), 0.02)])
        segments = np.stack([points[:-1], points[1:]], axis=1)
        nodes: list[Any] = [scene.add_line_segments(f"{name}/path", points=segments, colors=colour, thickness=0.05)]
        step = max(1, round(ARROW_EVERY_S * self.config.control_hz))
        heads = poses[::step]
        starts = np.column_stack([heads[:, :2], np.full(len(heads), 0.05)])
        tips = starts + 0.35 * np.column_stack([np.cos(heads[:, 2]), np.sin(heads[:, 2]), np.zeros(len(heads))])
        nodes.append(
            scene.add_arrows(
                f"{name}/headings",
                points=np.stack([starts, tips], axis=1),
                colors=colour,
                shaft_radius=0.015,
                head_radius=0.04,
                head_length=0.08,
            )
        )
        nodes.append(scene.add_label(f"{name}/label", label, position=(poses[0, 0], poses[0, 1], 0.25)))
        return nodes

    # -- teleop --------------------------------------------------------------------------
    def follow(self, session: TeleopSession) -> None:
        """Move the robot and its camera frustum to the session's pose (at most 15 Hz)."""
        now = time.monotonic()
        if now - self._last_follow < 1.0 / FOLLOW_HZ:
            return
        self._last_follow = now
        robot = session.info["robot"]
        pose = session.env.dynamics.camera_pose()
        # viser's frustum looks along its +z with +y down (OpenCV): right, down, forward.
        opencv = np.column_stack([-pose.rotation[:, 1], -pose.rotation[:, 2], pose.rotation[:, 0]])
        scene = self.server.scene
        with self._lock:
            if self._robot is None:
                self._robot = scene.add_box("/robot/base", color=(40, 40, 45), dimensions=(0.2, 0.15, 0.08))
                camera = self.config.camera
                self._frustum = scene.add_camera_frustum(
                    "/robot/camera",
                    fov=math.radians(camera.vertical_fov_deg),
                    aspect=camera.aspect,
                    scale=0.4,
                    color=(0, 160, 255),
                )
            self._robot.position = (robot["x"], robot["y"], 0.06)
            self._robot.wxyz = _yaw_wxyz(robot["yaw"])
            self._frustum.position = tuple(float(v) for v in pose.position)
            self._frustum.wxyz = _wxyz_from_matrix(opencv)

    def close(self) -> None:
        self.server.stop()
