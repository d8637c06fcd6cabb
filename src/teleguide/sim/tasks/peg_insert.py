"""Peg-in-hole: the left arm holds a socket by its handle, the right inserts a peg.

The hole leaves 2 mm of clearance per side behind a 4 mm chamfer. A peg that lands on
the chamfer is steered in only if the arm yields sideways, which a stiff position-copy
follower does not do unless its leader does; a peg that lands on the flat rim jams,
cocks in the gripper, or the arms push until collision detection stops them.
"""

from __future__ import annotations

import mujoco
import numpy as np

from teleguide.data.goal_frames import GoalFrame
from teleguide.sim.scene import SceneConfig
from teleguide.sim.script import Retry, Waypoint
from teleguide.sim.tasks.base import (
    DOWN_X,
    Task,
    TaskState,
    add_box,
    carry,
    set_free_pose,
    tilt,
)

PEG_HALF = 0.010  # peg cross-section half width, m
PEG_LEN = 0.10
CLEARANCE = 0.002  # per side
HOLE_HALF = PEG_HALF + CLEARANCE
WALL = 0.014  # socket wall thickness
CHAMFER = 0.004  # 45-degree lead-in at the hole's mouth
PLATE = 0.003  # thickness of the chamfer plates
BASE_T = 0.006  # base plate under the walls
SOCKET_H = 0.05
HANDLE_LEN = 0.12  # long enough that the two grippers clear each other
DEPTH_OK = 0.03  # peg bottom this far below the socket top counts as inserted


def _wall(body, index: int, yaw: float, half_length: float, rgba) -> None:
    """One wall of the socket facing the hole, with its chamfered inner top edge.

    In the wall's frame ``u`` points away from the hole centre, ``v`` along the wall.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    quat_yaw = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]

    def world(u, v=0.0):
        return [c * u - s * v, s * u + c * v]

    # Walls stand on the base plate, so that only the plate touches the table: a few
    # contacts instead of dozens while the socket sits there.
    h, inner, b = SOCKET_H, HOLE_HALF, BASE_T
    strip_h = (h - CHAMFER - b) / 2  # inner strip, lowered under the chamfer
    x, y = world(inner + CHAMFER / 2)
    add_box(
        body,
        f"socket_wall{index}_inner",
        [x, y, b + strip_h],
        [CHAMFER / 2, half_length, strip_h],
        0.01,
        rgba,
        quat=quat_yaw,
    )
    outer_w = (WALL - CHAMFER) / 2
    x, y = world(inner + CHAMFER + outer_w)
    add_box(
        body,
        f"socket_wall{index}",
        [x, y, (h + b) / 2],
        [outer_w, half_length, (h - b) / 2],
        0.04,
        rgba,
        quat=quat_yaw,
    )
    # Plate whose inner face runs from (inner, h - CHAMFER) up to (inner + CHAMFER, h).
    shift = PLATE / 2 / np.sqrt(2)
    x, y = world(inner + CHAMFER / 2 + shift)
    tilt_q = [np.cos(-np.pi / 8), 0, np.sin(-np.pi / 8), 0]  # -45 degrees about v
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, np.array(quat_yaw), np.array(tilt_q))
    add_box(
        body,
        f"socket_chamfer{index}",
        [x, y, h - CHAMFER / 2 - shift],
        [CHAMFER / np.sqrt(2), half_length, PLATE / 2],
        0.002,
        rgba,
        quat=quat,
    )


# Where the left hand grips the handle, seen from the hole's top with the socket level:
# this far out horizontally, this far down.
_GRIP_OUT = HOLE_HALF + WALL + HANDLE_LEN / 2 + 0.03
_GRIP_DOWN = 0.012
_LEVEL = float(np.arctan2(_GRIP_DOWN, _GRIP_OUT))


def _socket_level(seen: dict[str, np.ndarray]) -> np.ndarray:
    """The turn (world rotation vector) that would set the socket level again, from where
    the hole's top is seen against the handle: a push on the rim tilts the socket in the
    fingers about the horizontal axis across the handle."""
    d = seen["hole_top"] - seen["handle"]
    out = float(np.hypot(d[0], d[1]))
    if out < 1e-6:
        return np.zeros(3)
    along = np.array([d[0] / out, d[1] / out, 0.0])  # from the grip towards the hole
    axis = np.cross(along, [0.0, 0.0, 1.0])  # turning +angle about it raises the hole
    tilt = float(np.arctan2(d[2], out)) - _LEVEL
    return -tilt * axis


def _not_in(seen: dict[str, np.ndarray]) -> bool:
    """The peg visibly still at the mouth of the hole, not in it: it stopped on the rim."""
    return bool(seen["hole_top"][2] - seen["peg_bottom"][2] < CHAMFER)


class PegInsert(Task):
    """Bimanual peg-in-hole with small clearance.

    Recoverable: a peg that stops on the rim or the chamfer (the operator lifts it,
    re-aims and goes down again). Irreversible: a part dropped, the peg knocked over or
    twisted in the fingers, the socket tipped, the peg wedged cocked in the mouth (it
    cannot be lifted straight out), an e-stop.
    """

    name = "peg_insert"
    description = "left holds a socket by its handle, right inserts a peg (2 mm clearance)"
    tracked_bodies = ("socket", "peg")
    # The peg's bottom (its origin) from the hole's top, in the socket's frame.
    goal_frames = (GoalFrame("peg", "socket", (0.0, 0.0, SOCKET_H)),)

    def add_objects(self, spec: mujoco.MjSpec, scene: SceneConfig) -> None:
        """Socket (four walls, a floor, a handle toward the left arm) and a square peg."""
        socket = spec.worldbody.add_body(name="socket", pos=[0.45, 0.20, scene.table_height])
        socket.add_freejoint()
        grey = [0.6, 0.6, 0.65, 1]
        outer = HOLE_HALF + WALL
        for i, yaw in enumerate((0.0, np.pi / 2, np.pi, 1.5 * np.pi)):
            _wall(socket, i, yaw, outer if i % 2 == 0 else HOLE_HALF, grey)
        add_box(socket, "socket_floor", [0, 0, BASE_T / 2], [outer, outer, BASE_T / 2], 0.03, grey)
        add_box(
            socket,
            "socket_handle",
            [0, outer + HANDLE_LEN / 2, SOCKET_H - 0.012],
            [0.011, HANDLE_LEN / 2, 0.012],
            0.04,
            [0.3, 0.3, 0.35, 1],
        )
        socket.add_site(name="hole_top", pos=[0, 0, SOCKET_H])
        peg = spec.worldbody.add_body(name="peg", pos=[0.45, -0.20, scene.table_height])
        peg.add_freejoint()
        add_box(
            peg,
            "peg_geom",
            [0, 0, PEG_LEN / 2],
            [PEG_HALF, PEG_HALF, PEG_LEN / 2],
            0.08,
            [0.85, 0.55, 0.2, 1],
        )
        peg.add_site(name="peg_bottom", pos=[0, 0, 0])
        peg.add_site(name="peg_top", pos=[0, 0, PEG_LEN])

    def randomize(self, model, data, rng) -> None:
        """Socket and peg placed within +-1.5 cm and +-0.1 rad of nominal."""
        z = self.scene.table_height + 0.001
        set_free_pose(
            model,
            data,
            "socket",
            [0.45 + rng.uniform(-0.015, 0.015), 0.18 + rng.uniform(-0.015, 0.015), z],
            rng.uniform(-0.1, 0.1),
        )
        set_free_pose(
            model,
            data,
            "peg",
            [0.44 + rng.uniform(-0.015, 0.015), -0.20 + rng.uniform(-0.015, 0.015), z],
            rng.uniform(-0.1, 0.1),
        )
        self._lifted = {"socket": False, "peg": False}
        self._rest_z = {"socket": z, "peg": z}

    def objects(self, model, data) -> dict[str, np.ndarray]:
        """Handle centre, hole top, peg top and bottom."""
        handle = model.geom("socket_handle").id
        # Grip the handle towards its far end, away from the hole.
        grip = data.geom_xpos[handle] + data.geom_xmat[handle].reshape(3, 3)[:, 1] * 0.03
        return {
            "handle": grip,
            "hole_top": data.site("hole_top").xpos.copy(),
            "peg_top": data.site("peg_top").xpos.copy(),
            "peg_bottom": data.site("peg_bottom").xpos.copy(),
        }

    def script(self) -> dict[str, list[Waypoint]]:
        """Left: grasp the handle, lift the socket to the meeting point. Right: grasp the
        peg near its top, bring its tip over the hole, align, insert, release."""
        up = np.array([0, 0, 1.0])
        hold = np.array([0.45, 0.0, self.scene.table_height + 0.16])  # where the hole is presented
        hold[:2] += self.goal_shift

        def handle_to_hold(seen):  # move so that the hole ends up at ``hold``
            return seen["left_tcp"] + (hold - seen["hole_top"])

        left = [
            Waypoint(lambda s: s["handle"] + 0.10 * up, 0.0, rot=DOWN_X),
            Waypoint(lambda s: s["handle"] + 0.012 * up, 1.0, rot=DOWN_X, speed_scale=0.5),
            Waypoint(lambda s: s["left_tcp"] + 0.06 * up, 1.0, rot=DOWN_X, track=False),
            Waypoint(handle_to_hold, 1.0, rot=DOWN_X, dwell=0.5),
            # Keep it there, and level, until the peg is in (the episode ends first).
            Waypoint(handle_to_hold, 1.0, rot=DOWN_X, dwell=120.0, level=_socket_level),
        ]

        right = [
            Waypoint(lambda s: s["peg_top"] + 0.10 * up, 0.0, rot=DOWN_X),
            Waypoint(lambda s: s["peg_top"] - 0.022 * up, 1.0, rot=DOWN_X, speed_scale=0.5),
            Waypoint(lambda s: s["right_tcp"] + 0.15 * up, 1.0, rot=DOWN_X, track=False),
            Waypoint(
                carry("hole_top", "peg_bottom", "right_tcp", 0.06),
                1.0,
                rot=DOWN_X,
                after=("left", 3),
            ),
            Waypoint(
                carry("hole_top", "peg_bottom", "right_tcp", 0.01),
                1.0,
                rot=DOWN_X,
                speed_scale=0.4,
                dwell=0.5,
            ),
            Waypoint(
                carry("hole_top", "peg_bottom", "right_tcp", -DEPTH_OK - 0.008),
                1.0,
                rot=DOWN_X,
                speed_scale=0.25,
                dwell=1.0,
                retry=Retry(
                    missed=_not_in,
                    back_off=Waypoint(
                        lambda s: s["right_tcp"] + 0.03 * up, 1.0, rot=DOWN_X, track=False
                    ),
                    resume=4,  # hover over the hole again, re-aimed, and go down
                    cause="peg_on_rim",
                ),
            ),
        ]
        return {"left": left, "right": right}

    def evaluate(self, model, data) -> TaskState:
        """Inserted when the peg bottom is 3 cm into the hole; failures: dropped parts,
        a peg knocked over or twisted in the hand."""
        peg, socket = model.body("peg").id, model.body("socket").id
        bottom = data.site("peg_bottom").xpos
        hole = data.site("hole_top").xpos
        for name, bid in (("peg", peg), ("socket", socket)):
            z = data.xpos[bid][2]
            if z > self._rest_z[name] + 0.04:
                self._lifted[name] = True
            elif self._lifted[name] and z < self._rest_z[name] + 0.01:
                return TaskState(False, f"{name}_dropped")
        if tilt(data, peg) > 0.5:
            return TaskState(
                False, "peg_knocked_over" if not self._lifted["peg"] else "peg_twisted"
            )
        if tilt(data, socket) > 0.6:
            return TaskState(False, "socket_tipped")
        depth = hole[2] - bottom[2]
        peg_axis = data.xmat[peg].reshape(3, 3)[:, 2]
        socket_axis = data.xmat[socket].reshape(3, 3)[:, 2]
        cocked = np.arccos(np.clip(peg_axis @ socket_axis, -1, 1)) > 0.2
        # Wedged: cocked with its tip inside the bore, past the chamfer (two-point contact
        # in the hole, Whitney 1982). Cocked on the rim or the chamfer it is not wedged: it
        # can be lifted off and tried again.
        inside = CHAMFER < depth < DEPTH_OK
        if cocked and inside and np.linalg.norm(bottom[:2] - hole[:2]) < 0.03:
            return TaskState(False, "peg_jammed")
        centred = np.linalg.norm(bottom[:2] - hole[:2]) < HOLE_HALF
        return TaskState(bool(depth > DEPTH_OK and centred), None)
