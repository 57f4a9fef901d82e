# The reference planner's decision for one stow (/stow/* topics) or one pod stow (/pod/stow).
std_msgs/Header header
string stow_id

# False when the planner could not choose (message says why).
bool success
string message

# Index into candidates of the chosen intent.
uint32 chosen_index
StowIntent chosen
# Every candidate that was scored, with its predicted DLO (m) and confidence.
StowIntent[] candidates
float32[] candidate_dlo_m
float32[] candidate_confidence
# A one-line explanation of the choice.
string reason

# Pod stows: index into the PodStow's bins of the chosen bin, and its bin_id; for each
# candidate the index into the PodStow's bins of its bin (as long as candidates). A
# single-bin stow: chosen_bin 0, bin_id empty, candidate_bin empty.
uint32 chosen_bin
string bin_id
uint32[] candidate_bin
