# The six ARMBench item attributes of the item to be stowed.
bool rigid
bool round
bool square
bool conveyable
bool foldable
bool fragile
