# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The pymunk engine: a frontal-plane fabric bin in 2D, rendered flat with OpenCV."""
