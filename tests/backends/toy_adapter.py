"""A toy backend for the entry-point test: the TCP moves exactly as commanded, objects
stay where they were placed. It shows the whole of what an adapter implements."""
import numpy as np

from mortar_bench.backends import Backend
from mortar_bench.tasks.spec import BodyState, SimState


class KinematicToyBackend(Backend):
    name = "toy"

    def reset(self, initial):
        self.time, self.tcp = 0.0, np.asarray(initial.tcp_pos, float).copy()
        self.objects = {o.name: np.asarray(initial.object_pos.get(o.name, self.tcp + o.held_offset), float)
                        for o in self.task.objects}
        self.velocity = np.zeros(3)
        return self.read()

    def apply(self, command):
        self.velocity = np.asarray(command.tcp_velocity)

    def advance(self):
        self.tcp = self.tcp + self.velocity * self.task.dt
        self.time += self.task.dt

    def read(self):
        bodies = {n: BodyState(p, np.array([1.0, 0, 0, 0]), np.zeros(3)) for n, p in self.objects.items()}
        return SimState(self.time, self.tcp.copy(), self.velocity.copy(), 0.0, bodies)
