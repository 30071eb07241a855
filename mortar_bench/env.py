"""The gymnasium environment: a task realised by a backend, scored by STL."""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from mortar_bench.backends import Backend, SimulationError, get_backend
from mortar_bench.tasks import UnknownNameError, get_task
from mortar_bench.tasks.spec import FINGER_OPEN_WIDTH, Command, SimState, TaskSpec
from mortar_bench.tasks.stl import robustness

#: a free object this far below the table has fallen through it
FLOOR_TOLERANCE = -0.05


@dataclass(frozen=True)
class EnvSnapshot:
    """A point of an episode to branch from (:meth:`MortarEnv.snapshot`)."""

    backend: object
    episode: tuple


class MortarEnv(gym.Env):
    """``task x backend``. Episodes last ``task.horizon`` steps and end by truncation; the
    only termination is a simulation error. ``info`` holds the step's STL signals and
    reward terms, and at the last step the trajectory's robustness under every spec.

    ``spec`` picks the specification that decides ``info["is_success"]``.
    """

    metadata = {"render_modes": []}

    def __init__(self, task: str | TaskSpec, backend: str = "mujoco", spec: str = "standard", **backend_options: Any):
        self.task = get_task(task) if isinstance(task, str) else task
        if spec not in self.task.specs:
            raise UnknownNameError(
                f"task {self.task.name!r} has no {spec!r} spec; choose one of: {', '.join(self.task.specs)}"
            )
        self.spec_name = spec
        self.backend_name = backend
        self.backend: Backend = get_backend(backend)(self.task, **backend_options)
        self.observation_space = gym.spaces.Box(-5.0, 5.0, (self.task.obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.task.action_dim,), np.float32)
        self._closed_width = self.task.closed_finger_width()
        self._state: SimState | None = None
        self._signals: dict[str, list[float]] = {}
        self._steps = 0
        self._fingers_open = False
        self._released = False
        self._sim_error: str | None = None
        self._obs = np.zeros(self.task.obs_dim, np.float32)
        self._monitors = self.task.running_monitors()

    # -- gymnasium API ----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        initial = self.task.sample_initial(self.np_random)
        self._state = self.backend.reset(initial)
        self._steps = 0
        self._fingers_open = False
        self._released = False
        self._sim_error = None
        signals = self.task.signals(self._state)
        self._signals = {k: [v] for k, v in signals.items()}
        for monitor in self._monitors:
            monitor.reset()
        self._obs = self.task.observe(self._state, [m.update(signals) for m in self._monitors])
        return self._obs.copy(), {"stl_signals": {k: v[0] for k, v in self._signals.items()}}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if self._steps >= self.task.horizon:
            raise RuntimeError(f"the episode is over after {self.task.horizon} steps; call reset()")
        if self._sim_error is not None:
            raise RuntimeError(f"the episode ended with a simulation error ({self._sim_error}); call reset()")
        action = self._validated(action)
        self._fingers_open = self.task.fingers_open(self._state) or (self.task.finger_rule_latches and self._fingers_open)
        self._released = self._released or self._fingers_open
        command = Command(
            tcp_velocity=action.astype(float) * self.task.max_speed,
            finger_width=FINGER_OPEN_WIDTH if self._fingers_open else self._closed_width,
            release=self._released,
        )
        info: dict[str, Any] = {}
        try:
            self.backend.apply(command)
            self.backend.advance()
            state = self.backend.read()
            signals = self.task.signals(state)
            running = [m.update(signals) for m in self._monitors]
            obs = self.task.observe(state, running)
            self._check_sane(state, obs)
        except SimulationError as err:
            self._steps += 1
            self._sim_error = str(err)
            info.update(sim_error=str(err), robustness={k: float("-inf") for k in self.task.specs}, is_success=False)
            return self._obs.copy(), 0.0, True, False, info
        self._state = state
        self._steps += 1
        self._obs = obs
        terms = self.task.reward(state)
        for k, v in signals.items():
            self._signals[k].append(v)
        info["stl_signals"] = signals
        info["reward_terms"] = terms
        truncated = self._steps >= self.task.horizon
        if truncated:
            # at the last step the running monitors hold the trajectory's robustness: no need
            # to re-evaluate the trace (trajectory_robustness, rtamt, is the tests' reference)
            info["robustness"] = dict(zip(self.task.specs, running))
            info["is_success"] = info["robustness"][self.spec_name] > 0
        return self._obs.copy(), float(sum(terms.values())), False, truncated, info

    # -- helpers ----------------------------------------------------------------------
    def trajectory_robustness(self) -> dict[str, float]:
        """Robustness of the trajectory so far under each of the task's specs, by rtamt from
        the recorded signals: the reference the running monitors are checked against."""
        return {name: robustness(f, self._signals, self.task.control_hz) for name, f in self.task.specs.items()}

    def _validated(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not math.isfinite(a.sum()):  # inf - inf is NaN, so the sum catches all
            raise ValueError(f"action contains NaN or inf: {a}")
        return np.minimum(np.maximum(a, -1.0), 1.0)

    @staticmethod
    def _check_sane(state: SimState, obs: np.ndarray) -> None:
        """Raise for a state no simulator should produce; ``obs`` covers every quantity
        the task reads, so one finiteness check over it suffices."""
        if not math.isfinite(obs.sum()):
            raise SimulationError(f"non-finite simulator state at t = {state.time:.3f} s")
        for name, body in state.bodies.items():
            if body.pos[2] < FLOOR_TOLERANCE:
                raise SimulationError(f"object {name!r} fell through the floor (z = {body.pos[2]:.3f} m)")

    @property
    def elapsed_steps(self) -> int:
        """Control steps taken in the current episode."""
        return self._steps

    def snapshot(self) -> "EnvSnapshot":
        """Everything the rest of the episode depends on: the simulator's state, the STL
        monitors and the finger rule's latches. :meth:`restore` continues from here exactly,
        as often as asked; :meth:`discard` frees it."""
        if self._state is None:
            raise RuntimeError("call reset() before snapshot()")
        episode = (self._state, self._steps, self._fingers_open, self._released, self._sim_error, self._obs.copy(),
                   {k: list(v) for k, v in self._signals.items()}, copy.deepcopy(self._monitors))
        return EnvSnapshot(self.backend.snapshot(), episode)

    def restore(self, snapshot: "EnvSnapshot") -> np.ndarray:
        """Return to ``snapshot``; gives the observation there."""
        self.backend.restore(snapshot.backend)
        (self._state, self._steps, self._fingers_open, self._released, self._sim_error, obs, signals,
         monitors) = snapshot.episode
        self._obs = obs.copy()
        self._signals = {k: list(v) for k, v in signals.items()}
        self._monitors = copy.deepcopy(monitors)
        return self._obs.copy()

    def discard(self, snapshot: "EnvSnapshot") -> None:
        self.backend.discard(snapshot.backend)

    def push(self, name: str, delta_velocity) -> None:
        """An external impulse on object ``name`` before the next step (see ``Backend.push``)."""
        if self._state is None:
            raise RuntimeError("call reset() before push()")
        self.backend.push(name, delta_velocity)

    @property
    def sim_time(self) -> float:
        return 0.0 if self._state is None else self._state.time

    def close(self) -> None:
        self.backend.close()
