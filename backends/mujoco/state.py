"""Read a task's :class:`SimState` out of MuJoCo data, and place its free bodies: shared by every adapter whose physics
is MuJoCo (the suite's own model and robosuite's), so both report the same quantities."""
from __future__ import annotations

import mujoco
import numpy as np

from mortar_bench.tasks.spec import BodyState, SimState

_SITE, _BODY = int(mujoco.mjtObj.mjOBJ_SITE), int(mujoco.mjtObj.mjOBJ_BODY)


def place_free_body(data: mujoco.MjData, qpos_adr: int, qvel_adr: int, pos: np.ndarray,
                    linvel: np.ndarray | None = None) -> None:
    """Put a free-jointed body at ``pos``, upright, moving at ``linvel`` (at rest if None)."""
    data.qpos[qpos_adr:qpos_adr + 3] = pos
    data.qpos[qpos_adr + 3:qpos_adr + 7] = (1.0, 0.0, 0.0, 0.0)
    if linvel is not None:
        data.qvel[qvel_adr:qvel_adr + 3] = linvel


class StateReader:
    """TCP site, finger joints and task bodies, resolved to ids once.

    ``finger_signs`` turn the two finger joints' positions into the opening: +1 where a
    joint's coordinate grows as the fingers open."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, tcp_site: int, bodies: dict[str, int],
                 finger_qpos: tuple[int, int], finger_signs: tuple[float, float] = (1.0, 1.0)) -> None:
        self.model, self.data = model, data
        self.tcp_site, self.bodies = tcp_site, bodies
        self.finger_qpos, self.finger_signs = finger_qpos, finger_signs
        self._vel6 = np.zeros(6)

    def read(self) -> SimState:
        m, d, vel = self.model, self.data, self._vel6
        mujoco.mj_objectVelocity(m, d, _SITE, self.tcp_site, vel, 0)
        tcp_vel = vel[3:].copy()
        bodies = {}
        for name, bid in self.bodies.items():
            mujoco.mj_objectVelocity(m, d, _BODY, bid, vel, 0)
            bodies[name] = BodyState(d.xpos[bid].copy(), d.xquat[bid].copy(), vel[3:].copy())
        (a, b), (sa, sb) = self.finger_qpos, self.finger_signs
        width = float(sa * d.qpos[a] + sb * d.qpos[b])
        return SimState(time=float(d.time), tcp_pos=d.site_xpos[self.tcp_site].copy(), tcp_vel=tcp_vel,
                        finger_width=width, bodies=bodies)
