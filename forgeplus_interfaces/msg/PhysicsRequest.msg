# Lockstep physics, control -> sim: step this integration state (mj_getState,
# mjSTATE_INTEGRATION: time, qpos, qvel, act, warmstart, controls...) by one control
# tick ("hold": the controls held over all substeps; "drive": the joint drives pull to
# params = q_ref [rad] at every substep, the first substep's torques in the state) or by
# one substep ("substep"). In real time, "idle" stops the sim's clock (the episode is over).
uint64 seq
uint64 base_tick  # the sim tick whose state this request's state was computed from
string kind
uint32 substep
uint32 substeps
float64[] state
float64[] params
