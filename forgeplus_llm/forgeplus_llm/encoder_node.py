"""``encoder_node``: the force-signature encoder as a ROS 2 service, in the slow layer.

A thin node over :class:`~forgeplus_llm.signature.SignatureEncoder`: ``encode_signature``
(:class:`forgeplus_interfaces.srv.EncodeSignature`) turns a failure window's raw history
into the paper's compact signature. The control node asks it for every recovery
decision, then hands the signature to the supervisor. The encoder refuses anything that
names F_break (it never gets it here: the request has no such field).

    .venv/bin/python -m forgeplus_llm.encoder_node
"""
from __future__ import annotations

import sys

import numpy as np
from rclpy.node import Node

from forgeplus_interfaces.srv import EncodeSignature
from forgeplus_sim.transport.names import ENCODE_SIGNATURE
from forgeplus_sim.transport.node_main import run_node

from .errors import InvariantViolation
from .messages import signature_to_msg
from .signature import SignalHistory, SignatureEncoder

__all__ = ["EncoderNode", "main"]



class EncoderNode(Node):
    def __init__(self) -> None:
        super().__init__("encoder")
        self.encoder = SignatureEncoder()
        self.create_service(EncodeSignature, ENCODE_SIGNATURE, self._on_encode)
        self.get_logger().info("encoder up")

    def _on_encode(self, request: EncodeSignature.Request, response: EncodeSignature.Response) -> EncodeSignature.Response:
        force = np.frombuffer(request.ft_force_n)
        height, tilt = np.frombuffer(request.height_above_target_m), np.frombuffer(request.grip_tilt_deg)
        if force.size != 3 * height.size or tilt.size != height.size or height.size == 0 or request.ctrl_dt_s <= 0:
            response.ok, response.error = False, (
                f"a window is n x 3 forces, n heights and n tilts with n > 0 and ctrl_dt_s > 0; got {force.size} "
                f"forces, {height.size} heights, {tilt.size} tilts, ctrl_dt_s {request.ctrl_dt_s:g}")
            return response
        history = SignalHistory(force.reshape(-1, 3), height, tilt, float(request.ctrl_dt_s))
        try:
            signature = self.encoder.encode(history, {"task": request.task, "failure": request.failure})
        except (InvariantViolation, ValueError) as err:
            response.ok, response.error = False, f"{type(err).__name__}: {err}"
            self.get_logger().error(f"refused to encode: {response.error}")
            return response
        signature_to_msg(signature, request.failure, response.signature)
        response.ok = True
        return response


def main(argv: list[str] | None = None) -> int:
    return run_node(EncoderNode, argv)


if __name__ == "__main__":
    sys.exit(main())
