"""Symbolic reference trajectory q_d = A sin(2 pi f t), with its analytic derivative."""

from __future__ import annotations

import casadi as ca
import numpy as np

from .config import Reference

__all__ = ["build_reference"]


def build_reference(ref: Reference) -> ca.Function:
    """t -> (q_ref, qdot_ref), each of length n."""
    t = ca.SX.sym("t")
    A, f = np.asarray(ref.amplitude), np.asarray(ref.frequency)
    w = 2 * np.pi * f
    return ca.Function(
        "reference", [t], [A * ca.sin(w * t), A * w * ca.cos(w * t)], ["t"], ["q_ref", "qdot_ref"]
    )
