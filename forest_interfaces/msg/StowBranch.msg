# A branched stow: one of several intents executed from the same saved pre-stow state
# (`forest sim --branches`). Published on /stow/branch with the event's header stamp, beside
# its /stow/outcome (whose success and lo_after_m - lo_before_m are the branch's realized
# failure flag and LO change). Measurement data: no node reads it.
std_msgs/Header header
string stow_id

# Shared by the branches of one pre-stow state (the executed branch's stow id).
string group_id

# 0: the branch the bin's chain continued from; 1..count-1: counterfactual branches.
uint16 branch
uint16 count

# The same intent executed again from the same state with independent execution noise:
# what an oracle that executes a candidate sees (the ceiling of any ranking). The LO before
# is the outcome's lo_before_m.
bool repeat_success
float32 repeat_lo_after_m
