# Contacts on the held part over one control tick (all physics substeps). Forces [N].
# "env" is everything that is not the gripper; the grip itself is reported apart.
std_msgs/Header header
uint32 tick
float64 peak_env_normal_n         # max over substeps of the summed env normal force
float64 mean_env_normal_n
float64 peak_single_env_normal_n  # largest single env contact
float64 final_env_normal_n
float64 grip_normal_n
int32 pads_touching
string[] touching                 # bodies (not the gripper) that touched the part
float64 tool_env_normal_n
