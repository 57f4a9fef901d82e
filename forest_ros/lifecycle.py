# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The one way a forest_ros node process starts, runs and shuts down."""

from __future__ import annotations

from collections.abc import Callable
import sys

import rclpy
from rclpy.executors import (
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)

from forest_model.errors import ForestError

__all__ = ['run_node']

#: the longest the spin waits before it looks at the context again (seconds).
_WAKE_S = 0.5


def run_node(name: str, make_node: Callable, argv=None, *, threads: int = 2,
             spin: bool = True) -> int:
    """init -> build node -> spin (or node.run()) -> shut the executor down, close, destroy,
    shut rclpy down (as ros2/examples does, in ``finally``). ``threads`` is the executor's:
    1 runs every callback in the spinning thread.

    SIGINT and SIGTERM end the spin through rclpy's signal handlers, including the race in
    which the context is shut down while the executor builds its wait set; the node's
    ``close()`` (when it has one) runs in every case, so recordings are closed. A ForestError or
    ValueError while building (bad parameter, unreadable checkpoint) prints one line and
    returns 1.
    """
    rclpy.init(args=argv if argv is not None else sys.argv)
    node = executor = None
    try:
        node = make_node()
        if spin:
            # One thread: rclpy's SingleThreadedExecutor. A node whose callbacks never wait
            # needs no more, and rclpy's MultiThreadedExecutor busy-loops while a client writes
            # to a service server that has died (docs/design.md, "Executors").
            executor = (SingleThreadedExecutor() if threads == 1
                        else MultiThreadedExecutor(num_threads=threads))
            executor.add_node(node)
            # executor.spin() waits without a timeout, and in about one shutdown in six on a
            # loaded machine the signal's wake-up of that wait was lost: the context was shut
            # down, the wait never returned (docs/design.md, "Shutdown"). Waking every
            # _WAKE_S sees the shut-down context within that time.
            while executor.context.ok():
                executor.spin_once(timeout_sec=_WAKE_S)
        else:
            node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ForestError, ValueError) as exc:
        print(f'{name}: error: {exc}', file=sys.stderr)
        return 1
    except Exception:
        # A signal can shut the context down while the executor is between waits; rclpy
        # then raises RCLError ("context is not valid") instead of ExternalShutdownException.
        # That is an ordinary shutdown; anything raised while the context is alive is not.
        if rclpy.ok():
            raise
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            if hasattr(node, 'close'):
                node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
