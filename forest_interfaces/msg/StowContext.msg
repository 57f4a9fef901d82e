# Everything about one stow except its images: published on /stow/context.
# header.stamp is shared by every message of the same stow event (images included) and
# is the key by which images and this message are synchronized.
std_msgs/Header header

# Unique id of this stow event.
string stow_id
# Id of the target bin; with header.stamp it links stows into multi-stow chains.
string bin_id

StowIntent intent
ItemProperties item

# Inner size of the bin opening in meters (width: wall to wall; height: floor to top).
float32 bin_width_m
float32 bin_height_m
