# The reference planner's decision for one stow.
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
