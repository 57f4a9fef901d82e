# What happened: published on /stow/outcome once the stow has been executed.
std_msgs/Header header
string stow_id
string bin_id

# False when the stow failed (item fell out, did not fit, ended outside the bin).
bool success

# Linear Opportunity before and after the stow, in meters; DLO = lo_after_m - lo_before_m.
float32 lo_before_m
float32 lo_after_m
