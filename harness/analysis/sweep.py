"""Reading tolerance curves (written by ``apeloop sweep``, :mod:`harness.eval.sweep`): placing a
real estimator's measured median target errors on the single-kind curves predicts its success
(:func:`predict_success`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harness.eval.records import Run

ERROR_OF_KIND = {"rot_deg": "rotation_error_deg", "trans_m": "translation_error_m", "axis_deg": "axis_angle_error_deg"}
"""The record's target error that each kind of injected error is placed by."""


def predict_success(curves: dict[str, list[dict[str, Any]]], run: Run) -> float:
    """Predicted success of ``run`` from its median target errors on the single-kind curves.

    Each curve, linearly interpolated, gives the success at that kind of error alone; relative
    to the zero-error success, the kinds are assumed to act independently (their ratios
    multiply).
    """
    base = curves["rot_deg"][0]["success_rate"]
    if base <= 0:
        return 0.0
    pred = base
    for kind, key in ERROR_OF_KIND.items():
        xs = [p["level"] for p in curves[kind]]
        ys = [p["success_rate"] for p in curves[kind]]
        err = run.median_target_error(key)
        err = min(err, xs[-1]) if np.isfinite(err) else xs[-1]
        pred *= float(np.interp(err, xs, ys)) / base
    return float(np.clip(pred, 0.0, 1.0))
