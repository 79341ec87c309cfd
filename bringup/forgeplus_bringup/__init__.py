"""forgeplus_bringup: plain-Python orchestration of the FORGE-plus node graph."""
from .ros_env import confined_env, domain_id_for_run, release_domain
from .process import NodeProcess

__all__ = ["confined_env", "domain_id_for_run", "release_domain", "NodeProcess"]
