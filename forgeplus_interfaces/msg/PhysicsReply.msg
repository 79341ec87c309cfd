# Lockstep physics, sim -> control: the state before the last physics step and after
# it; at the end of a tick, the tick's contact report.
uint64 seq
float64[] pre_state
float64[] post_state
bool tick_done
ContactReport report
