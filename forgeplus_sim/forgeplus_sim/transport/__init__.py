"""The ROS 2 transport every node of the graph shares (the MuJoCo core around it holds
simulation only and never imports rclpy):

- :mod:`.cdr`: CDR codecs of the per-tick messages, written and read directly;
- :mod:`.lockstep_cdr`: the lockstep link's request and reply codecs;
- :mod:`.lockstep`: the lockstep link between the control node's world and the sim node;
- :mod:`.lean_spin`: the spin loop of the per-tick nodes;
- :mod:`.intra`: intra-process delivery in a composed process;
- :mod:`.node_main`: a node process's life cycle (start, spin, signals, exit codes);
- :mod:`.names`: topic and service names;
- :mod:`.qos`: the QoS profiles.
"""
