"""The force signature to and from its ROS message (``forgeplus_interfaces/ForceSignature``)."""
from __future__ import annotations

from typing import Any

from .signature import ForceSignature

__all__ = ["signature_to_msg", "signature_from_msg"]


def signature_to_msg(signature: ForceSignature, failure: str, msg: Any) -> Any:
    """Fill ``msg`` (a ForceSignature message) with ``signature`` and its token."""
    msg.failure, msg.peak_axial_n, msg.net_insert_mm = failure, signature.peak_axial_N, signature.net_insert_mm
    msg.axial_rising, msg.lateral_bias = signature.axial_rising, signature.lateral_bias
    msg.contact_persist_ms, msg.slip_events = signature.contact_persist_ms, signature.slip_events
    msg.token = signature.token(failure)
    return msg


def signature_from_msg(msg: Any) -> tuple[ForceSignature, str]:
    """The signature a message carries, and its failure kind."""
    signature = ForceSignature(float(msg.peak_axial_n), float(msg.net_insert_mm), bool(msg.axial_rising),
                               msg.lateral_bias or "none", float(msg.contact_persist_ms), int(msg.slip_events))
    return signature, str(msg.failure)
