"""Releasing a held object hands it to physics and nothing else: a peg let go a few
millimetres off the hole's axis drops in on every backend. On PyBullet the hand's collisions,
switched on at release while the peg still reached into the hand's mesh, threw it off the
pillar instead (the first cause of PyBullet's peg-insertion failures, docs/zoo.md)."""
import numpy as np
import pytest

import mortar_bench
from mortar_bench.tasks.spec import FINGER_OPEN_WIDTH, Command, InitialState

HOLE = np.array([0.5, 0.0, 0.10])


@pytest.mark.parametrize("offset_mm", [0.0, 4.0, 8.0])
def test_a_peg_released_near_the_axis_drops_in(backend, offset_mm):
    env = mortar_bench.make("peg_in_hole", backend=backend)
    adapter, task = env.backend, env.task
    peg = task.object("peg")
    off = offset_mm / 1000 / np.sqrt(2)
    tip = HOLE + np.array([off, off, 0.015])  # the peg's tip 15 mm above the opening
    adapter.reset(InitialState(tcp_pos=tip - np.asarray(peg.held_offset), object_pos={"pillar": HOLE}))
    for _ in range(120):
        adapter.apply(Command(np.zeros(3), FINGER_OPEN_WIDTH, release=True))
        adapter.advance()
    rel = adapter.read().bodies["peg"].pos - HOLE
    env.close()
    assert np.hypot(rel[0], rel[1]) < 0.01 and rel[2] < -0.03, f"peg ended {np.round(rel * 1000, 1)} mm from the opening"
