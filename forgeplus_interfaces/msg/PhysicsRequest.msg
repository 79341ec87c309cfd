# Lockstep physics, control -> sim: step this integration state (mj_getState,
# mjSTATE_INTEGRATION: time, qpos, qvel, act, warmstart, controls...) by one control
# tick ("hold": the controls held over all substeps) or by one substep ("substep").
uint64 seq
string kind
uint32 substep
uint32 substeps
float64[] state
