# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""A minimal PredictStow server run as a separate process by test_predict_stow_dds.py."""

import sys

from forest_interfaces.msg import ForesightResult
from forest_interfaces.srv import PredictStow
from rclpy.node import Node

from forest_ros.lifecycle import run_node


class EchoPredictServer(Node):
    """Answers each candidate with a result echoing its intent and the request's image size."""

    def __init__(self):
        super().__init__('echo_predict_server')
        self.create_service(PredictStow, 'predict_stow', self.predict_callback)

    def predict_callback(self, request, response):
        if not request.candidates:
            response.success, response.message = False, 'candidates: K = 0'
            return response
        for intent in request.candidates:
            result = ForesightResult(stow_id=request.stow_id, success=True, intent=intent)
            result.label_image.height = request.pre_image.height
            result.label_image.width = request.pre_image.width
            response.results.append(result)
        response.success, response.message = True, f'{len(request.candidates)} candidates'
        return response


def main(argv=None) -> int:
    # The nodes' own start/spin/shutdown path, SIGTERM handling included.
    return run_node('echo_predict_server', EchoPredictServer, argv)


if __name__ == '__main__':
    sys.exit(main(sys.argv))
