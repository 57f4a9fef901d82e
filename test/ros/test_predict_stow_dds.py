# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A PredictStow call crosses real DDS between two processes (loopback, random domain)."""

from pathlib import Path
import subprocess
import sys

from forest_interfaces.msg import StowIntent
from forest_interfaces.srv import PredictStow
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from forest_ros import service_call


def test_predict_stow_service_in_another_process(ros_context):
    server = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name('echo_predict_server.py'))],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        node = rclpy.create_node('predict_stow_test_client', context=ros_context)
        executor = SingleThreadedExecutor(context=ros_context)
        executor.add_node(node)
        client = node.create_client(PredictStow, 'predict_stow')
        assert client.wait_for_service(timeout_sec=30.0), 'PredictStow service never appeared'

        request = PredictStow.Request(stow_id='dds-1')
        request.pre_image.height, request.pre_image.width = 48, 64
        request.candidates = [
            StowIntent(mode=StowIntent.MODE_DIRECT_INSERT, placement_box=[0.1, 0.2, 0.3, 1.0]),
            StowIntent(mode=StowIntent.MODE_SWEEP_INSERT, placement_box=[0.5, 0.2, 0.7, 1.0],
                       sweep_box=[0.5, 0.0, 0.9, 1.0]),
        ]
        response = service_call.call(executor, client, request, timeout_s=60.0,
                                     resend_after_s=10.0)
        assert response is not None, 'no answer over DDS within 60 s'
        assert response.success, response.message
        assert [r.intent.mode for r in response.results] == [0, 1]
        assert all(r.stow_id == 'dds-1' for r in response.results)
        assert response.results[1].label_image.width == 64

        empty = service_call.call(executor, client, PredictStow.Request(stow_id='dds-2'),
                                  timeout_s=60.0, resend_after_s=10.0)
        assert empty is not None and not empty.success
        assert 'K = 0' in empty.message
        executor.shutdown()
        node.destroy_node()
    finally:
        server.terminate()
        try:
            # SIGTERM ends the helper through the nodes' own run_node; an executor wait that
            # never returned kept it alive in 5 of 30 tries before run_node's wait was timed
            # (docs/design.md, "Shutdown")
            assert server.wait(timeout=20) == 0
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait(timeout=10)
            pytest.fail('echo_predict_server ignored SIGTERM for 20 s')
