"""A checkpoint (``forgeplus-policy/1``) is a ``torch.save`` of plain tensors and numbers
(loaded with ``weights_only=True``): the layers' weights and biases, the standardization
of the observation and of the 7 continuous action dimensions, a ``meta`` mapping (how it
was trained) and, if it has one, the ``release_head`` (weight, bias, threshold, meta).
:mod:`forgeplus_train.train_bc` writes them.
"""
from __future__ import annotations

import hashlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .errors import PolicyError
from .features import ACT_DIM
from .model import MlpPolicy, ReleaseHead

__all__ = ["CHECKPOINT_FORMAT", "load_checkpoint", "save_checkpoint"]

CHECKPOINT_FORMAT = "forgeplus-policy/1"


def save_checkpoint(policy: MlpPolicy, path: Path | str) -> Path:
    """Write ``policy`` as a checkpoint at ``path`` (its folder made if needed); ``path``."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def t(a: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))

    raw: dict[str, Any] = {"format": CHECKPOINT_FORMAT, "obs_dim": policy.obs_dim, "act_dim": ACT_DIM,
                           "weights": [t(w) for w in policy.weights], "biases": [t(b) for b in policy.biases],
                           "obs_mean": t(policy.obs_mean), "obs_std": t(policy.obs_std),
                           "act_mean": t(policy.act_mean), "act_std": t(policy.act_std), "meta": dict(policy.meta)}
    head = policy.release_head
    if head is not None:  # float64: the threshold was set on exactly these numbers
        raw["release_head"] = {"weight": torch.from_numpy(np.asarray(head.weight, dtype=np.float64)),
                               "bias": float(head.bias), "threshold": float(head.threshold),
                               "inputs": list(head.inputs), "window_ticks": head.window_ticks,
                               "meta": dict(head.meta)}
    torch.save(raw, path)
    return path


def load_checkpoint(path: Path | str) -> MlpPolicy:
    """The policy of the checkpoint at ``path``, with its ``path`` and ``sha256`` set."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise PolicyError(f"no policy checkpoint at {path}")
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - any unreadable file is the same refusal
        raise PolicyError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint: {err}") from err
    if not isinstance(raw, Mapping) or raw.get("format") != CHECKPOINT_FORMAT:
        found = raw.get("format") if isinstance(raw, Mapping) else type(raw).__name__
        raise PolicyError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint (format: {found!r})")
    try:
        def n(v: torch.Tensor) -> np.ndarray:
            out: np.ndarray = v.detach().cpu().numpy().astype(float)
            return out

        policy = MlpPolicy([n(w) for w in raw["weights"]], [n(b) for b in raw["biases"]], n(raw["obs_mean"]),
                     n(raw["obs_std"]), n(raw["act_mean"]), n(raw["act_std"]), dict(raw.get("meta", {})))
        head = raw.get("release_head")
        if head is not None:
            policy.release_head = ReleaseHead(n(head["weight"]), float(head["bias"]), float(head["threshold"]),
                                              dict(head.get("meta", {})), tuple(head["inputs"]),
                                              int(head["window_ticks"]))
    except (KeyError, AttributeError, TypeError) as err:
        raise PolicyError(f"{path}: a {CHECKPOINT_FORMAT} checkpoint lacks or mistypes {err}") from err
    policy.path, policy.sha256 = str(path.resolve()), hashlib.sha256(path.read_bytes()).hexdigest()
    return policy
