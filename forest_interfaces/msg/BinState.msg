# One bin of a pod as its camera sees it before a stow (a part of PodStow and PredictPod).

# Id of the bin (unique within its pod).
string bin_id
# Pre-stow frontal bin image, rgb8 or bgr8.
sensor_msgs/Image pre_image
# Pre-stow instance masks as a label image, mono16 (0 = background, i = item i), same size
# as pre_image.
sensor_msgs/Image pre_masks
# Inner size of the bin opening in meters (width: wall to wall; height: floor to top);
# finite and in (0, 10].
float32 bin_width_m
float32 bin_height_m
