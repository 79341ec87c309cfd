# Episode life cycle and what happened in it (published by control and evaluator).
std_msgs/Header header
uint32 episode
int64 seed
string run_id                     # the RunEpisode request's run_id (which asked-for episode this is)
string event                      # started, failure, decision, primitive_done, ended
uint32 tick
uint32 attempt
string detail_json                # event-specific facts as JSON (never F_break)
