"""The environment every process of the graph runs in: DDS confined to this machine.

Fast DDS with only its shared-memory transport (``FASTDDS_BUILTIN_TRANSPORTS=SHM``)
exchanges data through /dev/shm and binds no network socket at all.
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` adds UDP discovery, which bound sockets to
the external interface here (alone and with SHM alike), so it is removed. Each run gets its own ``ROS_DOMAIN_ID``, claimed
machine-wide (a lock file per domain), so that parallel runs (test workers, two sweeps, a
user's graph on a domain of their choosing) never see each other.
"""
from __future__ import annotations

import fcntl
import itertools
import os
import sys
import tempfile
from collections.abc import Mapping
from pathlib import Path

from .errors import BringupError

__all__ = ["CONFINED", "UNSET", "avoid_domain", "claim_domain", "confined_env", "domain_holder", "domain_id_for_run",
           "release_domain"]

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
_avoided: set[int] = set()  # domains this process found foreign nodes on: never claimed automatically again


def domain_id_for_run(seed: int | None = None) -> int:
    """A domain id of its own for one run, claimed machine-wide (:func:`claim_domain`).

    The search starts from ``seed`` if given, else from this process id and how many runs
    it has had, and takes the first domain of the automatic range (10-101) that no process
    holds: graphs of different processes (test workers, two sweeps, a user's graph on a
    domain of their choosing) never share a domain. The claim lasts until
    :func:`release_domain` or the end of the process. With every domain of the range claimed,
    a :class:`BringupError` says so."""
    span = _DOMAIN_HI - _DOMAIN_LO
    start = seed if seed is not None else os.getpid() + 37 * next(_runs)
    for k in range(span):
        domain = _DOMAIN_LO + (start + k) % span
        if domain not in _claimed and domain not in _avoided and _try_lock(domain):
            return domain
    raise BringupError(f"every ROS domain of {_DOMAIN_LO}-{_DOMAIN_HI - 1} is claimed by a graph of this machine "
                       f"({_LOCK_DIR}); stop one, or give domain_id outside that range")


def avoid_domain(domain_id: int) -> None:
    """Never hand out ``domain_id`` automatically again in this process (foreign nodes are on
    it: a tool that took no claim)."""
    _avoided.add(domain_id)


def claim_domain(domain_id: int) -> None:
    """Claim an explicitly chosen ``domain_id`` machine-wide, as :func:`domain_id_for_run`
    claims its own: a :class:`BringupError` names the process that holds it already."""
    if not 0 <= domain_id <= 232:
        raise BringupError(f"ROS_DOMAIN_ID must be 0..232, got {domain_id}")
    if domain_id in _claimed:
        raise BringupError(f"ROS domain {domain_id} is in use by another graph of this process (pid {os.getpid()}); "
                           "choose another domain_id, or leave it out (-1) for one of the graph's own")
    if not _try_lock(domain_id):
        raise BringupError(f"ROS domain {domain_id} is in use by another graph: {domain_holder(domain_id)}; "
                           "choose another domain_id, or leave it out (-1) for one of the graph's own")


def domain_holder(domain_id: int) -> str:
    """Who holds the claim of ``domain_id``, as its lock file says (``pid N: command``)."""
    try:
        text = (_LOCK_DIR / f"{domain_id}.lock").read_text().strip()
    except OSError:
        text = ""
    return text or "a process that did not say which"


def _try_lock(domain: int) -> bool:
    """Take ``domain``'s lock file (``<tmp>/forgeplus-ros-domains/<id>.lock``) if no process
    holds it, and write this process into it; whether it was taken."""
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    fd = os.open(_LOCK_DIR / f"{domain}.lock", os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:  # held by another process
        os.close(fd)
        return False
    os.ftruncate(fd, 0)
    os.write(fd, f"pid {os.getpid()}: {' '.join(sys.argv)[:300]}\n".encode())
    _claimed[domain] = fd
    return True


def release_domain(domain_id: int) -> None:
    """Give back a domain this process claimed (nothing for any other id)."""
    fd = _claimed.pop(domain_id, None)
    if fd is not None:
        os.ftruncate(fd, 0)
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
