"""Forward kinematics of the Franka Panda from its modified (Craig) DH table.

:func:`forward_kinematics` runs the numba kernel; :func:`forward_kinematics_numpy` is its
plain numpy twin (4x4 homogeneous transforms multiplied row by row), used by the tests
and by :func:`frame_origins` for drawing.
"""

from __future__ import annotations

import numpy as np

from ivspec.envs.panda import kernels
from ivspec.envs.panda.constants import N_JOINTS, PANDA_DH


def _as_configurations(q: np.ndarray) -> np.ndarray:
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != N_JOINTS:
        raise ValueError(f"joint angles must have shape (..., {N_JOINTS}), got {arr.shape}")
    return arr


def forward_kinematics(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flange position ``(..., 3)`` in metres and rotation ``(..., 3, 3)`` for ``q`` ``(..., 7)``
    joint angles in radians (no tool attached; see :data:`constants.PANDA_DH`)."""
    arr = _as_configurations(q)
    batch = arr.shape[:-1]
    flat = np.ascontiguousarray(arr.reshape(-1, N_JOINTS))
    pos = np.empty((flat.shape[0], 3))
    rot = np.empty((flat.shape[0], 3, 3))
    kernels._fk_batch(flat, pos, rot)
    return pos.reshape(*batch, 3), rot.reshape(*batch, 3, 3)


def _dh_transforms(q: np.ndarray) -> np.ndarray:
    """The 8 row transforms ``(..., 8, 4, 4)`` of the DH table for ``q`` (..., 7) radians."""
    thetas = np.concatenate([q, np.zeros((*q.shape[:-1], 1))], axis=-1)
    mats = np.zeros((*q.shape[:-1], len(PANDA_DH), 4, 4))
    for i, row in enumerate(PANDA_DH):
        ct, st = np.cos(thetas[..., i]), np.sin(thetas[..., i])
        ca, sa = np.cos(row.alpha), np.sin(row.alpha)
        m = mats[..., i, :, :]
        m[..., 0, 0], m[..., 0, 1], m[..., 0, 3] = ct, -st, row.a
        m[..., 1, 0], m[..., 1, 1], m[..., 1, 2], m[..., 1, 3] = st * ca, ct * ca, -sa, -row.d * sa
        m[..., 2, 0], m[..., 2, 1], m[..., 2, 2], m[..., 2, 3] = st * sa, ct * sa, ca, row.d * ca
        m[..., 3, 3] = 1.0
    return mats


def frame_origins(q: np.ndarray) -> np.ndarray:
    """Origins ``(..., 9, 3)`` of the base, joint 1-7 and flange frames (numpy), for drawing."""
    arr = _as_configurations(q)
    mats = _dh_transforms(arr)
    total = np.broadcast_to(np.eye(4), (*arr.shape[:-1], 4, 4)).copy()
    origins = [total[..., :3, 3].copy()]
    for i in range(len(PANDA_DH)):
        total = total @ mats[..., i, :, :]
        origins.append(total[..., :3, 3].copy())
    return np.stack(origins, axis=-2)


def forward_kinematics_numpy(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The numpy reference of :func:`forward_kinematics` (same shapes and units)."""
    arr = _as_configurations(q)
    mats = _dh_transforms(arr)
    total = np.broadcast_to(np.eye(4), (*arr.shape[:-1], 4, 4)).copy()
    for i in range(len(PANDA_DH)):
        total = total @ mats[..., i, :, :]
    return total[..., :3, 3], total[..., :3, :3]
