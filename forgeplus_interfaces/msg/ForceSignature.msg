# The compact force signature of a failure window (FORGE-plus, section 3.1).
# Never carries the breaking force.
std_msgs/Header header
string failure            # "jam" or "hover", the detector's word
float64 peak_axial_n      # largest |F_z| over the window [N]
float64 net_insert_mm     # descent of the part over the window [mm], positive = deeper
bool axial_rising
string lateral_bias       # "none" or "<sign><axis> steady|intermittent", e.g. "+x steady"
float64 contact_persist_ms
int32 slip_events
string token              # the one-line text the recovery selector reads
