"""forgeplus_llm: the slow layer of FORGE-plus (ROS-free core of the encoder and supervisor nodes).

The LLM emits a number and a menu choice; it never holds force authority. Everything a
backend returns is validated and clamped here before it can reach the fast loop.
"""
from .backends import BACKENDS, make_backend
from .budget import FALLBACK_BUDGET_N, BudgetDecision, BudgetSetter
from .errors import BackendError, InvariantViolation, LlmError
from .recovery import SAFE_DEFAULT_ACTION, RecoveryOutcome, RecoveryRequest, RecoverySelector
from .signature import ForceSignature, SignalHistory, SignatureEncoder

__all__ = [
    "BACKENDS", "make_backend", "FALLBACK_BUDGET_N", "BudgetDecision", "BudgetSetter", "BackendError",
    "InvariantViolation", "LlmError", "SAFE_DEFAULT_ACTION", "RecoveryOutcome", "RecoveryRequest",
    "RecoverySelector", "ForceSignature", "SignalHistory", "SignatureEncoder",
]
