"""Backend-neutral description of a task: the scene, what is sampled at reset, and the
functions of the simulator state that give observation, reward, finger command and STL
signals. Backends only *realise* these; they never re-implement task logic."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Literal, Mapping, Sequence

import numpy as np

from mortar_bench.tasks.stl import Formula, Predicate, RunningRobustness, instantaneous, predicates

Shape = Literal["box", "sphere", "cylinder"]
ObjectKind = Literal["free", "fixed", "marker"]
Attachment = Literal["none", "rigid", "grasp"]

#: Control frequency and horizon shared by every task (reference benchmark: 60 Hz, 5 s).
CONTROL_HZ = 60
HORIZON = 300

FINGER_OPEN_WIDTH = 0.08


@dataclass(frozen=True)
class GeomSpec:
    """One primitive of an object. ``size`` uses MuJoCo's half-size convention: box
    (hx, hy, hz), sphere (r,), cylinder (r, half-length)."""

    shape: Shape
    size: tuple[float, ...]
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ObjectSpec:
    """A rigid object of the scene.

    ``kind``: ``free`` bodies move under physics, ``fixed`` ones collide but never move
    (placed at reset), ``marker`` ones are visual only. ``attachment``: ``rigid`` objects
    are part of the hand for the whole episode (a held tray); ``grasp`` objects are held
    by a grasp constraint at reset and released for good the first time the finger rule
    opens the hand. ``held_offset`` is the object frame relative to the TCP, in the
    world-aligned frame of the (downward-pointing) hand.
    """

    name: str
    geoms: tuple[GeomSpec, ...]
    kind: ObjectKind = "free"
    mass: float = 0.1
    friction: float = 1.0
    rgba: tuple[float, float, float, float] = (0.8, 0.3, 0.3, 1.0)
    attachment: Attachment = "none"
    held_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def half_width(self) -> float:
        """Half the object's extent across the fingers (hand y axis) for the grasp width."""
        g = self.geoms[0]
        return g.size[1] if g.shape == "box" else g.size[0]


@dataclass(frozen=True)
class BodyState:
    pos: np.ndarray
    quat: np.ndarray  # (w, x, y, z)
    linvel: np.ndarray


@dataclass(frozen=True)
class SimState:
    """Everything a task may ask a backend for after a control period (base frame)."""

    time: float
    tcp_pos: np.ndarray
    tcp_vel: np.ndarray
    finger_width: float
    bodies: Mapping[str, BodyState]


@dataclass(frozen=True)
class InitialState:
    """A sample of the reset distribution: TCP start and the pose/velocity of each
    non-attached object (attached objects follow the TCP)."""

    tcp_pos: np.ndarray
    object_pos: Mapping[str, np.ndarray]
    object_vel: Mapping[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class Command:
    """What a backend applies for one control period: a TCP velocity (m/s, base frame),
    the finger opening and whether grasped objects are released from the hand."""

    tcp_velocity: np.ndarray
    finger_width: float
    release: bool


@dataclass(frozen=True)
class Range:
    """Uniform box sampling: ``centre ± half_extent`` per axis."""

    centre: tuple[float, float, float]
    half_extent: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        c = np.asarray(self.centre, dtype=float)
        h = np.asarray(self.half_extent, dtype=float)
        return c + rng.uniform(-1.0, 1.0, size=3) * h

    def contains(self, x: np.ndarray, tol: float = 1e-9) -> bool:
        return bool(np.all(np.abs(np.asarray(x) - self.centre) <= np.asarray(self.half_extent) + tol))


@dataclass(frozen=True)
class Feature:
    """A named block of the observation vector and the function computing it."""

    name: str
    size: int
    compute: Callable[[SimState], np.ndarray]


@dataclass(frozen=True)
class TaskSpec:
    """One manipulation task, defined once for every backend."""

    name: str
    env_id: str
    description: str
    tcp_start: Range
    workspace_low: tuple[float, float, float]
    workspace_high: tuple[float, float, float]
    max_speed: float
    objects: tuple[ObjectSpec, ...]
    object_ranges: Mapping[str, Range]
    object_velocities: Mapping[str, tuple[float, float, float]]
    features: tuple[Feature, ...]
    fingers_open: Callable[[SimState], bool]
    finger_rule_latches: bool
    signals: Callable[[SimState], dict[str, float]]
    reward: Callable[[SimState], dict[str, float]]
    specs: Mapping[str, Formula]
    #: the STL signals recomputed from the observation, through a getter of named features:
    #: what a repairer, which sees only (obs, action), can know of the spec's predicates
    observed_signals: Callable[[Callable[[str], np.ndarray]], dict[str, float]] | None = None
    notes: str = ""
    control_hz: int = CONTROL_HZ
    horizon: int = HORIZON
    action_dim: int = 3

    @property
    def dt(self) -> float:
        return 1.0 / self.control_hz

    @property
    def obs_dim(self) -> int:
        """The features, then one running robustness per spec (see :meth:`observe`)."""
        return sum(f.size for f in self.features) + len(self.specs)

    def feature_slice(self, name: str) -> slice:
        """Where feature ``name`` sits in the observation vector."""
        start = 0
        for f in self.features:
            if f.name == name:
                return slice(start, start + f.size)
            start += f.size
        if name == "running_robustness":
            return slice(start, start + len(self.specs))
        names = [f.name for f in self.features] + ["running_robustness"]
        raise KeyError(f"task {self.name!r} has no observation feature {name!r}; features: {names}")

    def object(self, name: str) -> ObjectSpec:
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise KeyError(f"task {self.name!r} has no object {name!r}")

    @property
    def grasped(self) -> ObjectSpec | None:
        return next((o for o in self.objects if o.attachment == "grasp"), None)

    @property
    def pushable(self) -> ObjectSpec | None:
        """The object an external push acts on: the held one, else the first loose free one
        (the ball); None where the task has neither (point_reach)."""
        loose = [o for o in self.objects if o.kind == "free" and o.attachment == "none"]
        return self.grasped or (loose[0] if loose else None)

    def sample_initial(self, rng: np.random.Generator) -> InitialState:
        """Draw from the reset distribution (a fixed number of draws, so seeds reproduce)."""
        tcp = self.tcp_start.sample(rng)
        pos = {name: r.sample(rng) for name, r in sorted(self.object_ranges.items())}
        vel = {name: np.asarray(v, dtype=float) for name, v in self.object_velocities.items()}
        return InitialState(tcp_pos=tcp, object_pos=pos, object_vel=vel)

    def closed_finger_width(self) -> float:
        """Finger opening while closed: just wider than a grasped object so the grasp
        constraint, not finger squeeze, holds it; fully closed otherwise."""
        held = self.grasped
        return 2.0 * held.half_width() + 0.002 if held is not None else 0.0

    def signals_from_obs(self, obs: np.ndarray) -> dict[str, float]:
        """The STL signals as far as the (clipped, float32) observation shows them."""
        if self.observed_signals is None:
            raise NotImplementedError(f"task {self.name!r} does not declare its signals as a function of the observation")
        return self.observed_signals(lambda name: np.asarray(obs, float)[self.feature_slice(name)])

    def constraints(self, spec: str) -> tuple[Predicate, ...]:
        """The per-step constraints a one-step safety layer enforces for ``spec``: each predicate
        under its temporal operator. For a ◇ spec this reads the liveness property as a state
        constraint, which is all a one-step layer can express."""
        return predicates(self.specs[spec])

    def constraint_values(self, spec: str, obs: np.ndarray) -> np.ndarray:
        """c(s) = −(instantaneous margin) of each of :meth:`constraints`: safe where ≤ 0."""
        signals = self.signals_from_obs(obs)
        return np.array([-instantaneous(p, signals) for p in self.constraints(spec)])

    def running_monitors(self) -> list[RunningRobustness]:
        """Fresh monitors of every spec, in ``specs`` order, for :meth:`observe`."""
        return [RunningRobustness(f, self.control_hz) for f in self.specs.values()]

    def observe(self, state: SimState, running: Sequence[float]) -> np.ndarray:
        """The features of ``state`` followed by each spec's running robustness, which the
        caller's :meth:`running_monitors` have just updated with this state's signals."""
        obs = np.concatenate([*(f.compute(state) for f in self.features), np.asarray(running, dtype=float)])
        # minimum/maximum, not np.clip: the same values without clip's Python-level wrapper
        return np.minimum(np.maximum(obs, -5.0), 5.0).astype(np.float32)
