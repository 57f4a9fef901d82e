# Online self-assessment, published when the real post-stow state arrives.
std_msgs/Header header
string stow_id

# False when the stow could not be scored; message then says why.
bool success
string message

# IoU of the predicted new-item mask and of the pre-existing items against the observed
# post-stow masks (matched to the pre-stow items by stage-1 item matching).
float32 n_iou
float32 o_iou
# The copy-paste + gravity baseline's N-IoU on the same stow, for comparison.
float32 baseline_n_iou
# Predicted DLO minus observed DLO (meters); NaN when the outcome is unknown.
float32 dlo_error_m
