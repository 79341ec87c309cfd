"""The QoS profiles of the graph's topics: the lockstep link's and the recorded topics'."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["LOCKSTEP_QOS", "RECORDED_QOS"]

LOCKSTEP_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
# The per-tick topics the evaluator records: a lockstep graph ticks as fast as sim and
# control can, and the evaluator (another process, the lowest priority in real time) may
# fall behind for a while on a loaded host; writer and reader keep this many samples each,
# ~15 s of ticks at lockstep speed, so that nothing is dropped while it catches up.
# TRANSIENT_LOCAL: a reader gets those samples even if it matched the writer after they
# were written. With VOLATILE, a fresh graph's first ticks were lost whenever discovery
# finished after the first publish: a volatile writer sends a newly matched reader only
# what it writes next, and a volatile reader that hears from a writer it has not yet
# matched skips what came before (seen: 75-353 ticks of the sim's topics missing from a
# first episode's bag, the writer already counting the reader as matched). The
# evaluator tells a replay of an episode from before it came up by its source timestamp.
RECORDED_QOS = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
