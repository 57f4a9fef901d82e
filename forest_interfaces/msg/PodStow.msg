# One item to stow into one of the bins of a pod: published on /pod/stow. The planner picks
# the bin and the intent (planner/choice).
# header.stamp is the key of the decision (planner/choice carries the same stamp).
std_msgs/Header header

# Unique id of this stow.
string stow_id
# Id of the pod.
string pod_id

# Top-down induct image of the new item, rgb8 or bgr8 (one image for every bin).
sensor_msgs/Image induct_image
ItemProperties item

# The bins that may take the item (at least one), as their cameras see them now.
BinState[] bins
