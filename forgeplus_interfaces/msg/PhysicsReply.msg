# Lockstep physics, sim -> control: the state before the last physics step and after
# it, and that step's sensor readings (mjData.sensordata); at the end of a tick, the
# tick's contact report.
uint64 seq
float64[] pre_state
float64[] post_state
float64[] sensordata
bool tick_done
ContactReport report
# Real time only, counted since the clock started: ticks that had no fresh command by
# their wall-clock deadline; overruns (ticks whose physics left the control node less
# than its share of the period, so the next tick waited) and how far the sim fell behind
# the wall clock [s]; placements (commands whose state the control node set outside
# physics: a reset, a staged part, a slip) taken whole however late; then, of this tick, the wall time since the previous tick started
# [s] and the wall time its physics took [s].
uint32 missed_deadlines
uint32 overruns
float64 behind_s
uint32 placements
float64 period_s
float64 step_s
