"""Why does a zoo policy drop the ball in ball_balance? A diagnostic of the tray's tilt.

Runs a zoo policy on the given seeds and prints, every half second, the ball's distance from the
tray centre (the spec's signal ``d``), the tray's tilt from level in degrees and the TCP speed,
then the episode's standard robustness and largest tilt. The tilt is not in the observation:
where a backend's controller lets the tray tilt, the ball rolls with no cue the policy can see
until it has moved.

    python examples/ball_balance_tray_tilt.py robosuite ppo 0,6,11,1
    python examples/ball_balance_tray_tilt.py mujoco ppo 0,6
"""
import sys

import numpy as np
from scipy.spatial.transform import Rotation

from mortar_bench.env import MortarEnv
from mortar_bench.policies.zoo import load_zoo_policy

PRINT_EVERY = 30  # control steps (0.5 s at 60 Hz)


def tilt_degrees(quat_wxyz: np.ndarray) -> float:
    """Angle between the tray's normal and the vertical."""
    normal_z = Rotation.from_quat(quat_wxyz, scalar_first=True).as_matrix()[2, 2]
    return float(np.degrees(np.arccos(np.clip(normal_z, -1.0, 1.0))))


def main(backend: str, algo: str, seeds: list[int]) -> None:
    env = MortarEnv("ball_balance", backend=backend)
    policy = load_zoo_policy(backend, "ball_balance", algo)
    try:
        for seed in seeds:
            obs, _ = env.reset(seed=seed)
            trace, largest, step = [], 0.0, 0
            while True:
                obs, _, terminated, truncated, info = env.step(policy(obs))
                state = env.backend.read()
                tray, ball = state.bodies["tray"], state.bodies["ball"]
                tilt = tilt_degrees(tray.quat)
                largest = max(largest, tilt)
                if step % PRINT_EVERY == 0:
                    d = float(np.hypot(*(ball.pos[:2] - tray.pos[:2])))
                    trace.append(f"{step * env.task.dt:.1f}s d={d:.2f} tilt={tilt:.1f}° "
                                 f"v={np.linalg.norm(state.tcp_vel):.2f}")
                step += 1
                if terminated or truncated:
                    break
            print(f"seed {seed}: robustness {info['robustness']['standard']:+.3f}, largest tilt {largest:.1f}°")
            print("   " + " | ".join(trace))
    finally:
        env.close()


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2], [int(s) for s in sys.argv[3].split(",")])
