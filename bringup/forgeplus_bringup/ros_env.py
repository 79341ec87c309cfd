"""The environment every process of the graph runs in: DDS confined to this machine.

Fast DDS with only its shared-memory transport (``FASTDDS_BUILTIN_TRANSPORTS=SHM``)
exchanges data through /dev/shm and binds no network socket at all.
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` adds UDP discovery, which bound sockets to
the external interface here (alone and with SHM alike), so it is removed. Each run gets its own ``ROS_DOMAIN_ID`` so
that parallel runs (test workers, two sweeps) never see each other.
"""
from __future__ import annotations

import itertools
import os
from collections.abc import Mapping

__all__ = ["CONFINED", "UNSET", "confined_env", "domain_id_for_run"]

CONFINED: dict[str, str] = {
    "FASTDDS_BUILTIN_TRANSPORTS": "SHM",
    "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
}
# Removed from the environment: with SHM, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST makes
# the rmw add UDP discovery, which bound sockets to 0.0.0.0 and the external interface
# here (a test checks that no process of the graph binds off loopback).
UNSET: tuple[str, ...] = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY",
                          "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")

_DOMAIN_LO, _DOMAIN_HI = 10, 101  # well inside Fast DDS's valid range (0..232)


_runs = itertools.count()


def domain_id_for_run(seed: int | None = None) -> int:
    """A domain id for one run: from ``seed`` if given, else from this process id and
    how many runs it has had (two graphs up at once in one process stay apart)."""
    key = os.getpid() + 37 * next(_runs) if seed is None else seed
    return _DOMAIN_LO + key % (_DOMAIN_HI - _DOMAIN_LO)


def confined_env(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with DDS confined and ``domain_id`` set."""
    if not 0 <= domain_id <= 232:
        raise ValueError(f"ROS_DOMAIN_ID must be 0..232, got {domain_id}")
    env = dict(os.environ if base is None else base)
    for key in UNSET:
        env.pop(key, None)
    env.update(CONFINED)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    return env
