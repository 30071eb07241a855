"""The seam between the task layer and a simulator.

A backend realises a :class:`~mortar_bench.tasks.spec.TaskSpec`: it builds the scene from
the spec's objects, places them from an :class:`InitialState`, applies a Cartesian
:class:`Command` and advances one control period, and reads a :class:`SimState`. It knows
nothing of observations, rewards, finger rules or STL: those stay in the task layer, so a
backend with its own robot model and controller stack (robosuite's OSC, say) fits as long
as it can follow a TCP velocity with the hand pointing down.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

from mortar_bench.tasks.spec import Command, InitialState, SimState, TaskSpec


class SimulationError(RuntimeError):
    """The physics became invalid (NaN state, rejected accelerations): the episode ends."""


class Backend(ABC):
    """One simulator instance realising one task. Subclasses build the scene in
    ``__init__``; options are backend-specific keyword arguments."""

    #: registry name, e.g. ``"mujoco"``
    name: ClassVar[str]

    def __init__(self, task: TaskSpec) -> None:
        self.task = task

    @abstractmethod
    def reset(self, initial: InitialState) -> SimState:
        """Place robot and objects as sampled and return the state at t = 0."""

    @abstractmethod
    def apply(self, command: Command) -> None:
        """Set the controller's targets for the coming control period."""

    @abstractmethod
    def advance(self) -> None:
        """Simulate one control period (``task.dt`` seconds); may raise SimulationError."""

    @abstractmethod
    def read(self) -> SimState:
        """The quantities the task asks for: TCP, fingers and every task object."""

    def push(self, name: str, delta_velocity) -> None:
        """Add ``delta_velocity`` (m/s, world frame) to free object ``name``: an external
        impulse, for the harness's ``push`` fault. Backends that cannot say so."""
        raise NotImplementedError(f"backend {self.name!r} cannot push objects")

    def snapshot(self) -> object:
        """The whole simulator state, to :meth:`restore` later and continue exactly as from
        here: what counterfactual data collection branches from. Backends that cannot say so."""
        raise NotImplementedError(f"backend {self.name!r} cannot snapshot its state")

    def restore(self, snapshot: object) -> None:
        """Return to a state taken by :meth:`snapshot` (any number of times)."""
        raise NotImplementedError(f"backend {self.name!r} cannot restore a snapshot")

    def discard(self, snapshot: object) -> None:
        """Free what a snapshot holds in the simulator; the default holds nothing there."""

    def close(self) -> None:
        """Release simulator resources; the default has none to release."""
