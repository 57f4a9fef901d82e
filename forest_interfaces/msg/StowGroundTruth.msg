# Simulator ground truth of item identities: for measurement code only, never a model
# input. Published on /stow/ground_truth.
std_msgs/Header header
string stow_id

# post_label_of_pre[i] is the post-stow label id of the item with pre-stow label i + 1,
# or 0 when that item is not visible after the stow.
uint16[] post_label_of_pre
# Post-stow label id of the new item (0 when it is not visible).
uint16 new_item_post_label
