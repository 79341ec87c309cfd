"""Probe: a per-substep trace around the largest contact spike of one episode.

    .venv/bin/python benchmarks/probes/probe_spike_trace.py 100 steel_gear 7200 [expert|learned]

Arguments: the ceiling [N], the object class, the seed, the policy (default expert), the
step cap [s] (default 8).
Prints, for the 14 substeps before the spike and 6 after: the time [ms], the summed
normal force on the part from everything but the pads [N], each pad's normal force on
it [N], the two finger joints [mm], the finger equality's constraint force [N], the
part's speed [m/s] and the arm's joint speed norm [rad/s].

The finding it backs: docs/findings-skill.md, section 3; docs/findings-skill.md, section 6; docs/findings-skill.md, section 16.
"""
import sys
import numpy as np
import mujoco
from forgeplus_sim import World, default_config, sensing
from forgeplus_control.episode import run_episode, EpisodeSettings
f, cls, seed = float(sys.argv[1]), sys.argv[2], int(sys.argv[3])
policy = sys.argv[4] if len(sys.argv) > 4 else "expert"
cap_s = float(sys.argv[5]) if len(sys.argv) > 5 else 8.0
world = World(default_config("gear", "franka_hand", cls))
m, d = world.model, world.data
part = m.body("part").id
cat = world._geom_cat
pads = set(world.pad_geom_ids.tolist())
fl, fr = m.joint("finger_left"), m.joint("finger_right")
rows = []
orig = sensing.ContactAccumulator.add_substep
def add(self, data):
    orig(self, data)
    env = 0.0
    padn = {}
    for i in range(data.ncon):
        c = data.contact[i]
        g0, g1 = int(c.geom[0]), int(c.geom[1])
        b0, b1 = m.geom_bodyid[g0], m.geom_bodyid[g1]
        if part not in (b0, b1):
            continue
        other = g1 if b0 == part else g0
        fn = abs(float(data.efc_force[c.efc_address]))
        if other in pads:
            padn[m.geom(other).name] = padn.get(m.geom(other).name, 0.0) + fn
        else:
            env += fn
    eq = [float(data.efc_force[j]) for j in range(data.nefc) if data.efc_type[j] == mujoco.mjtConstraint.mjCNSTR_EQUALITY]
    rows.append((data.time, env, padn, float(d.qpos[fl.qposadr[0]]), float(d.qpos[fr.qposadr[0]]), eq[:2],
                 np.linalg.norm(d.qvel[m.jnt_dofadr[m.joint("part_free").id]:][:3]),
                 float(np.linalg.norm(d.qvel[world.arm_dof_adr]))))
sensing.ContactAccumulator.add_substep = add
skill = None
if policy != "expert":
    from forgeplus_control.policy import load_skill
    skill = load_skill(policy, "gear", "franka_hand")[0]
r = run_episode(world, seed, f, None, EpisodeSettings(k_max=0, step_cap_s=cap_s), skill=skill)
print("seated", r.seated, "peak", round(r.peak_contact_n, 1))
k = int(np.argmax([x[1] for x in rows]))
print("time_ms env_N pads_N finger_l_mm finger_r_mm eq_force part_v arm_qd")
for row in rows[max(0, k - 14):k + 6]:
    forces = {n[-6:]: round(v, 1) for n, v in row[2].items()}
    print(f"{row[0]*1000:9.2f} {row[1]:8.1f} {forces} {row[3]*1000:7.3f} {row[4]*1000:7.3f} "
          f"{[round(e, 1) for e in row[5]]} {row[6]:.3f} {row[7]:.3f}")
