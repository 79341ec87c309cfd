# Lockstep physics, sim -> control: the state before the last physics step and after
# it; at the end of a tick, the tick's contact report.
uint64 seq
float64[] pre_state
float64[] post_state
bool tick_done
ContactReport report
# Real time only: ticks that had no fresh command by their wall-clock deadline (since the
# clock started), the wall time since the previous tick started [s], and the wall time
# this tick's physics took [s].
uint32 missed_deadlines
float64 period_s
float64 step_s
