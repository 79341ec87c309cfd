"""The graph's topic and service names, in one place for every node (all depend on
forgeplus_sim). ROS-free: plain strings."""
from __future__ import annotations

__all__ = [
    "WRENCH", "CONTACT", "JOINT_STATES", "PART_POSE", "CLOCK", "SIM_REQUEST", "SIM_REPLY", "COMMAND",
    "EPISODE_EVENTS", "RUN_EPISODE", "ENCODE_SIGNATURE", "SET_BUDGET", "SELECT_RECOVERY", "GRAPH_SERVICES",
]

# topics of the sim node
WRENCH = "/forgeplus/wrench"  # geometry_msgs/WrenchStamped: compensated wrist wrench, world frame
CONTACT = "/forgeplus/contact"  # forgeplus_interfaces/ContactReport: the tick's contact forces on the part
JOINT_STATES = "/forgeplus/joint_states"  # sensor_msgs/JointState: the arm
PART_POSE = "/forgeplus/part_pose"  # geometry_msgs/PoseStamped: the part, world frame
CLOCK = "/clock"  # rosgraph_msgs/Clock: sim time
SIM_REQUEST = "/forgeplus/sim/request"  # lockstep: control -> sim
SIM_REPLY = "/forgeplus/sim/reply"  # lockstep: sim -> control
# topics of the control node
COMMAND = "/forgeplus/command"  # forgeplus_interfaces/ClampedCommand: every tick, after the ForceClamp
EPISODE_EVENTS = "/forgeplus/episode_events"  # forgeplus_interfaces/EpisodeEvent: started, ended
# services
RUN_EPISODE = "/forgeplus/run_episode"  # control node
ENCODE_SIGNATURE = "/forgeplus/encode_signature"  # encoder node
SET_BUDGET = "/forgeplus/set_budget"  # supervisor node
SELECT_RECOVERY = "/forgeplus/select_recovery"  # supervisor node
GRAPH_SERVICES = (RUN_EPISODE, ENCODE_SIGNATURE, SET_BUDGET, SELECT_RECOVERY)  # up: the graph is up
