"""The environment every process of the graph runs in: DDS confined to this machine.

Fast DDS with only its shared-memory transport (``FASTDDS_BUILTIN_TRANSPORTS=SHM``)
exchanges data through /dev/shm and binds no network socket at all.
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` adds UDP discovery, which bound sockets to
the external interface here (alone and with SHM alike), so it is removed. Each run gets its own ``ROS_DOMAIN_ID`` so
that parallel runs (test workers, two sweeps) never see each other.
"""
from __future__ import annotations

import fcntl
import itertools
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

__all__ = ["CONFINED", "UNSET", "confined_env", "domain_id_for_run", "release_domain"]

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
_LOCK_DIR = Path(tempfile.gettempdir()) / "forgeplus-ros-domains"
_claimed: dict[int, int] = {}  # domain id -> the descriptor holding its lock


def domain_id_for_run(seed: int | None = None) -> int:
    """A domain id for one run: from ``seed`` if given; else one claimed machine-wide.

    A claimed id starts from this process id and how many runs it has had, and takes the
    first domain whose lock file (``<tmp>/forgeplus-ros-domains/<id>.lock``) no process
    holds: graphs of different processes (test workers, two sweeps) never share a domain,
    where ids derived from process ids alone collided now and then (a test then saw the
    other worker's services as its own). The claim lasts until :func:`release_domain` or
    the end of the process; with every domain claimed, the id is derived as before."""
    span = _DOMAIN_HI - _DOMAIN_LO
    if seed is not None:
        return _DOMAIN_LO + seed % span
    start = os.getpid() + 37 * next(_runs)
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    for k in range(span):
        domain = _DOMAIN_LO + (start + k) % span
        if domain in _claimed:
            continue
        fd = os.open(_LOCK_DIR / f"{domain}.lock", os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # held by another process
            os.close(fd)
            continue
        _claimed[domain] = fd
        return domain
    return _DOMAIN_LO + start % span


def release_domain(domain_id: int) -> None:
    """Give back a domain :func:`domain_id_for_run` claimed (nothing for any other id)."""
    fd = _claimed.pop(domain_id, None)
    if fd is not None:
        os.close(fd)  # closing the descriptor releases its lock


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
