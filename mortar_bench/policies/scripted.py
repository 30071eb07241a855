"""Hand-written reference controllers, one per task, reading only the observation.

They prove that each task is solvable in every backend and give MORTAR a policy that
needs no training. Each is a proportional controller on task features with a few phases
decided from the observation itself (no memory), so it is a true ``obs -> action`` map."""
from __future__ import annotations

import numpy as np

from mortar_bench.tasks.spec import TaskSpec

GRAVITY = 9.81


def _toward(error: np.ndarray, gain: float) -> np.ndarray:
    return np.clip(gain * error, -1.0, 1.0).astype(np.float32)


class ScriptedController:
    """``obs -> action`` for one task, dispatched by task name."""

    def __init__(self, task: TaskSpec) -> None:
        self.task = task
        self._act = getattr(self, f"_{task.name}", None)
        if self._act is None:
            raise ValueError(f"no scripted controller for task {task.name!r}")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self._act(np.asarray(obs, dtype=float))

    def _get(self, obs: np.ndarray, feature: str) -> np.ndarray:
        return obs[self.task.feature_slice(feature)]

    def _released(self, obs: np.ndarray) -> bool:
        return self._get(obs, "finger_width")[0] > 0.6  # width x 10: fingers opened

    def _point_reach(self, obs: np.ndarray) -> np.ndarray:
        return _toward(-self._get(obs, "tcp_minus_target"), 6.0)

    def _cube_stack(self, obs: np.ndarray) -> np.ndarray:
        if self._released(obs):
            return np.array([0.0, 0.0, 0.6], np.float32)
        error = self._get(obs, "cube_minus_target")
        aligned = np.hypot(error[0], error[1]) < 0.004
        # hover 9 cm above the target (outside the 8 cm release radius), then descend
        height = 0.055 if aligned else 0.09
        return _toward(np.array([0.0, 0.0, height]) - error, 6.0)

    def _peg_in_hole(self, obs: np.ndarray) -> np.ndarray:
        if self._released(obs):
            return np.zeros(3, np.float32)
        error = self._get(obs, "peg_minus_hole")
        aligned = np.hypot(error[0], error[1]) < 0.003
        height = 0.01 if aligned else 0.035
        return _toward(np.array([0.0, 0.0, height]) - error, 6.0)

    def _ball_balance(self, obs: np.ndarray) -> np.ndarray:
        # A ball rolling on a level tray moves 2/7 as far as the tray does, so once it has
        # landed on a still tray, sliding the tray under it re-centres it and leaves it at
        # rest. Moving during the landing would set it rolling for good: wait first.
        error = self._get(obs, "tray_minus_ball")
        if error[2] < -0.03:  # still falling
            return np.zeros(3, np.float32)
        return _toward(np.array([-error[0], -error[1], 0.0]), 3.0)

    def _ball_catch(self, obs: np.ndarray) -> np.ndarray:
        ball, vel = self._get(obs, "ball_pos"), self._get(obs, "ball_linvel")
        tool = ball + self._get(obs, "tool_minus_ball")
        # time until the ball falls to the tool's height: z + vz t - g t^2 / 2 = z_tool
        dz = ball[2] - tool[2]
        disc = vel[2] ** 2 + 2.0 * GRAVITY * max(dz, 0.0)
        t_hit = (vel[2] + np.sqrt(disc)) / GRAVITY
        intercept = ball + vel * t_hit
        return _toward(np.array([intercept[0] - tool[0], intercept[1] - tool[1], 0.0]), 10.0)
