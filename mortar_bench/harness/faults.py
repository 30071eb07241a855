"""Fault scenarios: each one seeded gymnasium wrapper, defined once for every backend.

The paper's RQ2 evaluates the original policies without faults (``none``); the others are
this suite's own. A fault sits on one side of the repairer: ``policy`` faults corrupt what
the policy proposes, so the repairer sees (and may undo) them; ``plant`` faults happen
between the repairer and the robot or its sensors, so policy and repairer see the same
corrupted world. The harness stacks ``policy faults → repairer → plant faults → env``.

Every wrapper draws from its own generator, seeded at ``reset(seed=...)`` from the episode
seed and a per-fault stream, so all methods of a cell meet the same fault on the same seed.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Literal

import gymnasium as gym
import numpy as np

from mortar_bench.tasks import UnknownNameError

Side = Literal["policy", "plant"]


class _SeededWrapper(gym.Wrapper):
    """A wrapper whose randomness restarts from ``[stream, seed]`` at every seeded reset."""

    stream: int = 0

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.rng = np.random.default_rng([self.stream, 0])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self.rng = np.random.default_rng([self.stream, seed])
        obs, info = self.env.reset(seed=seed, options=options)
        self.restart()
        return self.observe(obs), info

    def restart(self) -> None:
        """Per-episode state, after the generator is seeded."""

    def observe(self, obs: np.ndarray) -> np.ndarray:
        return obs

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(self.act(np.asarray(action, np.float64)))
        return self.observe(obs), reward, terminated, truncated, info

    def act(self, action: np.ndarray) -> np.ndarray:
        return action


class ActionNoise(_SeededWrapper):
    """The policy's action plus AR(1) Gaussian noise (σ, correlation time): the noisy
    policy of data collection, now at evaluation time."""

    stream = 0xAC7

    def __init__(self, env: gym.Env, sigma: float, correlation: float) -> None:
        self.sigma = float(sigma)
        dt = 1.0 / env.unwrapped.task.control_hz
        self.rho = float(np.exp(-dt / correlation)) if correlation > 0 else 0.0
        super().__init__(env)
        self.low, self.high = env.action_space.low.astype(np.float64), env.action_space.high.astype(np.float64)

    def restart(self) -> None:
        self.noise = self.rng.normal(0.0, self.sigma, self.low.shape)

    def act(self, action: np.ndarray) -> np.ndarray:
        out = np.clip(action + self.noise, self.low, self.high)
        self.noise = self.rho * self.noise + np.sqrt(1.0 - self.rho**2) * self.rng.normal(0.0, self.sigma, self.low.shape)
        return out


class ObservationNoise(_SeededWrapper):
    """White Gaussian noise on every observed quantity (the STL score still comes from the
    true state): a noisy sensor that policy and repairer share."""

    stream = 0x0B5

    def __init__(self, env: gym.Env, sigma: float) -> None:
        self.sigma = float(sigma)
        super().__init__(env)

    def observe(self, obs: np.ndarray) -> np.ndarray:
        noisy = obs + self.rng.normal(0.0, self.sigma, obs.shape)
        return np.clip(noisy, self.observation_space.low, self.observation_space.high).astype(obs.dtype)


class ActionDelay(_SeededWrapper):
    """Each action reaches the robot ``steps`` control periods late; until then the robot
    holds still (zero TCP velocity)."""

    stream = 0xDE1

    def __init__(self, env: gym.Env, steps: int) -> None:
        if int(steps) < 1:
            raise ValueError(f"delay steps must be at least 1, got {steps}")
        self.steps = int(steps)
        super().__init__(env)

    def restart(self) -> None:
        self.queue = [np.zeros(self.action_space.shape) for _ in range(self.steps)]

    def act(self, action: np.ndarray) -> np.ndarray:
        self.queue.append(action)
        return self.queue.pop(0)


class Push(_SeededWrapper):
    """One external impulse per episode on the task's held object or ball: a velocity
    change of ``speed`` m/s in a random horizontal direction, at a uniformly random step of
    [``earliest``, ``latest``] seconds."""

    stream = 0x9A5

    def __init__(self, env: gym.Env, speed: float, earliest: float, latest: float) -> None:
        task = env.unwrapped.task
        if task.pushable is None:
            raise ValueError(f"the push fault needs a free object; task {task.name!r} has none "
                             f"(tasks with one: cube_stack, peg_in_hole, ball_balance, ball_catch)")
        self.target = task.pushable.name
        self.speed = float(speed)
        self.window = (int(round(earliest * task.control_hz)), int(round(latest * task.control_hz)))
        super().__init__(env)

    def restart(self) -> None:
        self.step_count = 0
        self.at = int(self.rng.integers(self.window[0], self.window[1] + 1))
        angle = self.rng.uniform(0.0, 2.0 * np.pi)
        self.delta = self.speed * np.array([np.cos(angle), np.sin(angle), 0.0])

    def act(self, action: np.ndarray) -> np.ndarray:
        if self.step_count == self.at:
            self.env.unwrapped.push(self.target, self.delta)
        self.step_count += 1
        return action


@dataclass(frozen=True)
class FaultKind:
    name: str
    side: Side
    build: Callable[..., gym.Wrapper] | None
    defaults: dict[str, float] = field(default_factory=dict)
    description: str = ""


#: ``sigma`` of ``action-noise`` defaults to the cell dataset's σ (filled in by the harness)
FAULTS: dict[str, FaultKind] = {f.name: f for f in (
    FaultKind("none", "plant", None, {}, "the original policy as trained (the paper's RQ2)"),
    FaultKind("action-noise", "policy", ActionNoise, {"sigma": float("nan"), "correlation": 0.25},
              "AR(1) noise on the policy's action, the data-collection σ unless given"),
    FaultKind("obs-noise", "plant", ObservationNoise, {"sigma": 0.01}, "Gaussian noise on the observation"),
    FaultKind("delay", "plant", ActionDelay, {"steps": 1}, "actions applied `steps` control periods late"),
    FaultKind("push", "plant", Push, {"speed": 0.5, "earliest": 1.0, "latest": 4.0},
              "one impulse on the held object or ball at a random time"),
)}


@dataclass(frozen=True)
class Fault:
    """A fault kind with its parameters, written ``name`` or ``name:key=value,...``."""

    name: str
    params: tuple[tuple[str, float], ...] = ()

    @classmethod
    def parse(cls, text: str) -> "Fault":
        name, _, rest = text.partition(":")
        if name not in FAULTS:
            raise UnknownNameError(f"unknown fault {name!r}; choose one of: {', '.join(FAULTS)}")
        kind = FAULTS[name]
        params = dict(kind.defaults)
        for item in filter(None, rest.split(",")):
            key, _, value = item.partition("=")
            if key not in kind.defaults:
                raise UnknownNameError(f"fault {name!r} has no parameter {key!r}; "
                                       f"parameters: {', '.join(kind.defaults) or 'none'}")
            try:
                params[key] = float(value)
            except ValueError:
                raise UnknownNameError(f"fault parameter {key}={value!r} is not a number") from None
        return cls(name, tuple(sorted(params.items())))

    @property
    def kind(self) -> FaultKind:
        return FAULTS[self.name]

    def with_defaults(self, **values: float) -> "Fault":
        """Fill parameters that are still unset (NaN) from ``values``."""
        params = {k: (values.get(k, v) if np.isnan(v) else v) for k, v in self.params}
        return Fault(self.name, tuple(sorted(params.items())))

    def unset(self) -> bool:
        """Whether a parameter still waits for its value from the harness (action-noise's σ)."""
        return any(np.isnan(v) for _, v in self.params)

    def label(self) -> str:
        return self.name + (":" + ",".join(f"{k}={v:g}" for k, v in self.params) if self.params else "")

    def wrap(self, env: gym.Env, side: Side) -> gym.Env:
        """``env`` wrapped with this fault if it acts on ``side``, else unchanged."""
        kind = self.kind
        if kind.build is None or kind.side != side:
            return env
        if self.unset():
            raise ValueError(f"fault {self.label()} has unset parameters")
        return kind.build(env, **dict(self.params))
