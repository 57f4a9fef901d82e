# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Online foresight: the engine a node serves (engine), the pure pre/post stow join (tracker),
the per-mode comparison with copy-paste + gravity that decides a fallback (fallback), and the
queues and statistics of serving (sync). No ROS here: forest_ros wires it to topics."""
