# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Calling a service from a client process, resending when an answer is lost."""

import time

from rclpy.client import Client
from rclpy.executors import Executor


def call(executor: Executor, client: Client, request, timeout_s: float = 120.0,
         resend_after_s: float = 30.0):
    """The service's response to `request`, or None when none came within `timeout_s`.

    A response can be lost even after `client.wait_for_service()` returned: the client sees
    the server before the server has matched the client's response reader, and the middleware
    (rmw_fastrtps waits 100 ms for that match) drops what it cannot deliver. On a loaded
    machine discovery takes longer than that. So when no answer comes within
    `resend_after_s` the request is sent again; use it only for requests that may be answered
    twice (PredictStow is: it changes nothing in the node).
    """
    deadline = time.monotonic() + timeout_s
    while True:
        future = client.call_async(request)
        left = deadline - time.monotonic()
        executor.spin_until_future_complete(future, timeout_sec=max(0.0, min(resend_after_s,
                                                                             left)))
        if future.done():
            return future.result()
        client.remove_pending_request(future)
        if time.monotonic() >= deadline:
            return None
