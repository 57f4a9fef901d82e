# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""run_node: a shutdown that races the executor is a clean exit; a real error is not."""

import subprocess
import sys
import textwrap

_SCRIPT = textwrap.dedent("""
    import sys
    import rclpy
    from rclpy.node import Node
    from forest_ros.lifecycle import run_node

    class Probe(Node):
        def __init__(self):
            super().__init__('lifecycle_probe')

        def run(self):
            if sys.argv[1] == 'shutdown-race':
                # What a SIGTERM between two executor waits does: the context goes away, and
                # the next rcl call raises RCLError ("the given context is not valid").
                rclpy.shutdown()
                self.create_guard_condition(lambda: None)
            raise RuntimeError('probe failed while the context is alive')

        def close(self):
            print('closed', flush=True)

    sys.exit(run_node('lifecycle_probe', Probe, argv=[], spin=False))
""")


def _run(case: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-c', _SCRIPT, case], capture_output=True, text=True,
                          timeout=60)


def test_shutdown_racing_the_executor_exits_cleanly_and_closes():
    done = _run('shutdown-race')
    assert done.returncode == 0, done.stderr
    assert 'closed' in done.stdout


def test_error_with_live_context_is_not_swallowed():
    done = _run('error')
    assert done.returncode == 1
    assert 'probe failed while the context is alive' in done.stderr
    assert 'closed' in done.stdout
