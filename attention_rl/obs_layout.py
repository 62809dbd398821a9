"""Layout of CrowdEnv's observation vectors, in one place for the writer and the readers.

crowdenv.env writes the ``ego`` and ``humans`` vectors by these names and attention_rl.obs reads them.
The module imports nothing, so the simulator takes it without torch, and stage 2, which reads
observations through attention_rl.obs, still runs without crowdenv (pymunk, numba).
"""

from __future__ import annotations

EGO_DIM = 9  # [px, py, vx, vy, radius, gx, gy, v_pref, theta]
HUMAN_DIM = 5  # [px, py, vx, vy, radius]
POS = slice(0, 2)  # ego and humans: position (m, world frame)
VEL = slice(2, 4)  # ego and humans: velocity (m/s)
RADIUS = 4  # ego and humans: radius (m)
EGO_GOAL = slice(5, 7)  # ego only: goal position (m)
EGO_V_PREF = 7  # ego only: preferred speed (m/s)
EGO_THETA = 8  # ego only: heading (rad)
