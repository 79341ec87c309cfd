# One control tick's command to the arm, after the ForceClamp (held over the tick's
# physics substeps). The sim advances one control period when it arrives (lockstep).
std_msgs/Header header
uint32 tick
float64[7] joint_torque_nm
bool grip_closed
float64 grip_force_n              # 0: the gripper's default force
geometry_msgs/Vector3 force_asked_n    # the wrench the law asked for, before the clamp
geometry_msgs/Vector3 force_applied_n  # after the clamp: never above F_max or 120 N
float64 f_max_n
bool saturated
string phase                      # learned, scripted, expert, await_decision, staging
uint32 attempt
