"""Probe: a held part (staged at the hand-off, seed 7200, Franka hand, on the joint drives)
given a force for a few physics substeps; does the grip rattle?

    .venv/bin/python benchmarks/probes/probe_grip_impulse.py steel_gear 1 200 1

Arguments: the object class, the axis (0 x, 1 y: the pinch axis, 2 z), the force [N],
the substeps it lasts. Prints the ticks (of the next 60) with one pad off the part, the
grip normal force range, the part's largest shift in the grip and the gripper opening
range (the hub is 35.5 mm).

The finding it backs: docs/findings-skill.md, section 3.
"""
import sys
import numpy as np
import mujoco
from forgeplus_sim import World, default_config
from forgeplus_sim.staging import stage, JointDrive
cls, axis, f, nsub = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])
world = World(default_config("gear", "franka_hand", cls))
res = stage(world, 7200)
drive = JointDrive(world, q_ref=res.drive_q_ref.copy())
m, d = world.model, world.data
part = m.body("part").id
state = {"armed": -1}
orig = mujoco.mj_step
def step(model, data, *a):
    if state["armed"] >= 0:
        data.xfrc_applied[part, axis] = f if state["armed"] < nsub else 0.0
        state["armed"] += 1
    return orig(model, data, *a)
mujoco.mj_step = step
for _ in range(12):
    drive.tick()
p0 = world.truth().part_in_tcp_pos_m.copy()
state["armed"] = 0
rows = []
for k in range(60):
    drive.tick()
    lc = world.last_contact
    shift_mm = (world.truth().part_in_tcp_pos_m - p0) * 1000
    rows.append((k, lc.pads_touching, lc.grip_normal_n, shift_mm, world.gripper_opening_m() * 1000))
mujoco.mj_step = orig
ones = [r[0] for r in rows if r[1] < 2]
print(f"{cls} {f} N along {'xyz'[axis]} for {nsub} substep(s): ticks with one pad {len(ones)} {ones[:10]}; "
      f"grip normal {min(r[2] for r in rows):.1f}-{max(r[2] for r in rows):.1f} N; "
      f"max shift in grip {max(np.abs(r[3]).max() for r in rows):.3f} mm; "
      f"opening {min(r[4] for r in rows):.2f}-{max(r[4] for r in rows):.2f} mm; end shift {np.round(rows[-1][3], 3)}")
