# Predicted change of Linear Opportunity for the intent executed in a stow.
std_msgs/Header header
string stow_id
# Learned DLO predictor applied to the predicted masks, meters.
float32 dlo_m
# Geometric LO change computed from the predicted masks, meters.
float32 dlo_geometric_m
