# A predicted post-stow bin state for one candidate intent.
std_msgs/Header header
string stow_id

# False when no prediction was made; message then says why.
bool success
string message

# The intent this prediction is for.
StowIntent intent

# Slot-aligned predicted instance masks, mono8 (0 or 255), at the pre-stow image size.
# slot_masks[0] is the new item; slot_masks[k] (k >= 1) is the pre-stow item with the k-th
# smallest label id (the item with label k when labels are 1..N).
sensor_msgs/Image[] slot_masks
# The same prediction as one label image, mono16: 0 = background, 1 = new item,
# k + 1 = slot k. Overlaps are resolved.
sensor_msgs/Image label_image
# Per-pixel probability that the new item occupies the pixel over all samples, 32FC1.
sensor_msgs/Image new_item_probability

# Predicted Delta Linear Opportunity in meters (learned DLO predictor on the masks).
float32 dlo_m
# The geometric LO change computed from the predicted masks (cross-check), in meters.
float32 dlo_geometric_m
# How far the new item's mask is to be trusted, in [0, 1]: the soft IoU of the learned
# placement prior's probabilities to the returned new-item mask (a model without that prior:
# the samples' agreement on it). Ranks the N-IoU; it is not a calibrated probability.
float32 confidence
# Wall time spent on this request, in milliseconds.
float32 latency_ms

uint32 steps
uint32 samples
string model
