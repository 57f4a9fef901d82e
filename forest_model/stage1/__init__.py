# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Stage 1: from pre/post snapshots to slot-aligned supervision (paper section 3.2)."""
