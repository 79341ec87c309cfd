"""The DDS domain claims of :mod:`forgeplus_bringup.ros_env`, without a graph: a domain found
with foreign nodes is passed over for a while, not for good, so that a process starting graphs
for long beside others never runs out of domains."""
from __future__ import annotations

import time

from forgeplus_bringup import ros_env
from forgeplus_bringup.ros_env import _DOMAIN_LO, avoid_domain, domain_id_for_run, release_domain


def test_a_domain_with_foreign_nodes_is_passed_over_for_a_while_not_for_good():
    domain = domain_id_for_run()
    release_domain(domain)
    avoid_domain(domain, for_s=0.5)
    other = domain_id_for_run(seed=domain - _DOMAIN_LO)  # the search starts at that very domain
    try:
        assert other != domain
    finally:
        release_domain(other)
    time.sleep(0.6)
    assert not ros_env._avoiding(domain)
    assert domain not in ros_env._avoided  # the process keeps no list that only grows
