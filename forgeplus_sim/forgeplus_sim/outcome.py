"""Task success from privileged state: the strict true seat and the standing bottle."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .world import World, quat_tilt_rad

__all__ = ["TaskOutcome", "task_outcome"]


@dataclass(frozen=True)
class TaskOutcome:
    """Where the part is relative to its target. Lengths [m]."""

    height_error_m: float  # part origin above its target height
    lateral_error_m: float  # part origin off the target axis
    tilt_deg: float
    seated: bool  # within the seat tolerance, upright, on the target (gear: the true seat)
    released: bool  # no pad touches the part
    hand_clear: bool  # released and the TCP well above the part's grip point
    success: bool  # gear: seated; bottle: standing in its cell, released, hand clear
    # upright and on the target, at or below the seat tolerance: pressed home. Under a seating
    # press an ABS gear sinks up to 0.85 mm into its seat (past the 0.6 mm tolerance) and
    # springs back; a release then is not one "before the seat" (docs/findings-skill.md)
    reached_seat: bool = False


def task_outcome(world: World) -> TaskOutcome:
    """Judge the current state of ``world`` against its task's success criteria."""
    task = world.task
    truth = world.truth()
    d = truth.part_pos_m - truth.target_pos_m
    lateral = float(np.hypot(d[0], d[1]))
    tilt = quat_tilt_rad(truth.part_up)
    on_target = tilt <= task.upright_tolerance_rad and lateral <= task.lateral_tolerance_m
    reached = on_target and float(d[2]) <= task.seat_tolerance_m
    seated = reached and float(d[2]) >= -task.seat_tolerance_m
    released = world.last_contact.pads_touching == 0 and world.last_contact.grip_normal_n == 0.0
    grip_point_z = truth.part_pos_m[2] + task.grip_height_m
    hand_clear = released and bool(truth.tcp_pos_m[2] > grip_point_z + 0.02)
    success = seated if task.name == "gear" else (seated and released and hand_clear)
    return TaskOutcome(float(d[2]), lateral, math.degrees(tilt), seated, released, hand_clear, success, reached)
