"""The Panda reaching task's constants: the DH table, joint limits, workspace box, action mapping.

Everything here is plain data that the docs, the specs (``specs/panda_workspace.ivs``)
and the tests refer to by name. Angles of the environment are in degrees, lengths in
metres; the kinematics take radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class DHRow:
    """One row of a modified (Craig) Denavit-Hartenberg table.

    The row's transform is ``RotX(alpha) @ TransX(a) @ RotZ(theta) @ TransZ(d)``, with
    ``theta`` the joint angle (0 for the fixed flange row).
    """

    name: str
    """The frame this row leads to: ``joint1`` .. ``joint7`` or ``flange``."""
    a: float
    """Link length along the previous frame's x axis, in metres (Craig's a_{i-1})."""
    d: float
    """Link offset along the new z axis, in metres."""
    alpha: float
    """Link twist about the previous frame's x axis, in radians (Craig's alpha_{i-1})."""
    revolute: bool = True
    """Whether the row carries a joint angle; the flange row is fixed."""


#: Franka Emika Panda, modified (Craig) DH convention, metres and radians.
#: Source: Franka Control Interface documentation ("Denavit-Hartenberg parameters"), as
#: used by roboticstoolbox-python ``models.DH.Panda`` (see ``../shared/panda/README.md``).
#: The flange row is the fixed 0.107 m offset to the flange; no tool (hand) is attached.
PANDA_DH: tuple[DHRow, ...] = (
    DHRow("joint1", a=0.0, d=0.333, alpha=0.0),
    DHRow("joint2", a=0.0, d=0.0, alpha=-math.pi / 2),
    DHRow("joint3", a=0.0, d=0.316, alpha=math.pi / 2),
    DHRow("joint4", a=0.0825, d=0.0, alpha=math.pi / 2),
    DHRow("joint5", a=-0.0825, d=0.384, alpha=-math.pi / 2),
    DHRow("joint6", a=0.0, d=0.0, alpha=math.pi / 2),
    DHRow("joint7", a=0.088, d=0.0, alpha=math.pi / 2),
    DHRow("flange", a=0.0, d=0.107, alpha=0.0, revolute=False),
)

#: Number of revolute joints of the arm.
N_JOINTS = 7
#: Joints the policy moves (joints 1-6, indices 0-5); joint 7 is held fixed.
N_ACTIVE = 6
#: Angle of the fixed joint 7, in degrees (it cannot move the flange position).
JOINT7_DEG = 0.0

#: The paper's joint range for joints 1-6, in degrees: [-120, 120].
PAPER_LIMIT_DEG = 120.0

#: Franka's real joint limits, in radians (Franka Control Interface documentation).
FRANKA_Q_MIN_RAD: tuple[float, ...] = (
    -2.8973,
    -1.7628,
    -2.8973,
    -3.0718,
    -2.8973,
    -0.0175,
    -2.8973,
)
FRANKA_Q_MAX_RAD: tuple[float, ...] = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)

#: The reachable workspace box of the flange with the paper's limits, in metres (found by
#: optimisation; ``../shared/panda/README.md``). The observation maps targets from it.
WORKSPACE_LOW: tuple[float, float, float] = (-0.8523, -0.8523, -0.4226)
WORKSPACE_HIGH: tuple[float, float, float] = (0.8523, 0.8523, 1.1853)

#: Number of discrete actions: two per active joint.
N_ACTIONS = 2 * N_ACTIVE
#: Observation size: 6 normalised joint angles, then the normalised target x, y, z.
OBS_DIM = N_ACTIVE + 3
#: Action ``a`` turns joint ``ACTION_JOINT[a]`` (0-based) ...
ACTION_JOINT: tuple[int, ...] = tuple(a // 2 for a in range(N_ACTIONS))
#: ... in direction ``ACTION_SIGN[a]``: +1 towards the upper limit (normalised 1) for even
#: actions, -1 towards the lower limit (normalised 0) for odd ones.
ACTION_SIGN: tuple[int, ...] = tuple(1 if a % 2 == 0 else -1 for a in range(N_ACTIONS))

#: Defaults of the environment's arguments.
DEFAULT_STEP_DEG = 2.0
DEFAULT_TOLERANCE = 0.05
DEFAULT_MAX_STEPS = 300
#: Radius within which the controller switches to its fine approach, and its goal, in metres.
FINE_RADIUS = 0.02
FINE_GOAL = 0.001
#: How many target configurations a reset draws at most while looking for a target that is
#: farther than ``tolerance`` from the start (the last draw is kept when all are closer).
MAX_TARGET_TRIES = 32


def joint_limits_deg(limits: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Lower and upper limits of all 7 joints in degrees for ``limits`` = "paper" | "franka".

    Joint 7 is held fixed at :data:`JOINT7_DEG`, so its range is that single value.
    """
    if limits == "paper":
        low = [-PAPER_LIMIT_DEG] * N_ACTIVE
        high = [PAPER_LIMIT_DEG] * N_ACTIVE
    elif limits == "franka":
        low = [math.degrees(v) for v in FRANKA_Q_MIN_RAD[:N_ACTIVE]]
        high = [math.degrees(v) for v in FRANKA_Q_MAX_RAD[:N_ACTIVE]]
    else:
        raise ValueError(f"limits must be 'paper' or 'franka', not {limits!r}")
    return (*low, JOINT7_DEG), (*high, JOINT7_DEG)
