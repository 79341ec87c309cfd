"""forgeplus_bringup: plain-Python orchestration of the FORGE-plus node graph."""
from .ros_env import confined_env, domain_id_for_run
from .process import NodeProcess

__all__ = ["confined_env", "domain_id_for_run", "NodeProcess"]
