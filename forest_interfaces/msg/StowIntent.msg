# How the robot plans to execute one stow (paper section 2).
#
# Boxes are [x1, y1, x2, y2] in normalized bin coordinates of the frontal bin image:
# x from the left wall (0) to the right wall (1), y from the top of the bin opening (0)
# down to the bin floor (1). x1 < x2 and y1 < y2, all values in [0, 1].

uint8 MODE_DIRECT_INSERT=0
uint8 MODE_SWEEP_INSERT=1

# MODE_DIRECT_INSERT or MODE_SWEEP_INSERT.
uint8 mode

# Planned placement region of the new item.
float32[4] placement_box

# Sweep region: the plank enters at the sweep box's edge on the placement box's side and
# travels to the opposite edge, pushing existing items away; the item is then inserted in
# the cleared space. Meaningful only when mode == MODE_SWEEP_INSERT.
float32[4] sweep_box
