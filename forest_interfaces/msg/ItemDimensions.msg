# Catalogue dimensions of the item to be stowed (optional; bags/README.md "Induct station").
# Published on /stow/induct/dimensions with the event's header stamp, and carried by
# PredictStow. A catalogue's figures: noisy, and sometimes missing.
std_msgs/Header header
string stow_id

# The three edges of the item's bounding box in meters, in any order; 0 = not known (all
# three or none). Non-finite, negative or implausible values (an edge over 3 m) are refused.
float32 length_m
float32 width_m
float32 height_m
# Weight in kg; 0 = not known.
float32 weight_kg
