"""The layout of ``posture.json``: one writer for the arms' eq. 8 (:meth:`PostureResult.to_dict
<ergotasks.posture.problem.PostureResult.to_dict>`) and the trunk problem
(:func:`ergotasks.posture.trunk.trunk_result_dict`)."""

from __future__ import annotations

from typing import Any


def posture_summary(
    result: Any,
    q: tuple[dict, dict],
    points: tuple[dict, dict],
    evaluation: tuple[dict, dict],
    parameters: dict[str, Any],
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """JSON-ready summary of a posture solve ``result`` (a :class:`PostureResult`).

    Args:
        q: The initial and optimised joint angles, ``{"left": [...], "right": [...], ...}``.
        points: Their joint centres, side -> {shoulder, elbow, wrist} (and others) [m].
        evaluation: Their evaluations (``score``, ``manipulability_deviation``, ``cost``, ...).
        parameters: The problem's parameters.
        extra: Keys added after the scores (the trunk problem's), in order.
    """
    (q0, q1), (p0, p1), (before, after) = q, points, evaluation
    out: dict[str, Any] = {
        "status": result.status,
        "message": result.message,
        "backend": result.backend,
        "iterations": result.iterations,
        "solve_time_s": result.solve_time_s,
    }
    if extra and "trunk" in extra:
        out["trunk"] = extra["trunk"]
    out |= {
        "q_init": q0,
        "q_opt": q1,
        "points_init": p0,
        "points_opt": p1,
        "wrist_init": {s: p0[s]["wrist"] for s in ("left", "right")},
        "wrist_opt": {s: p1[s]["wrist"] for s in ("left", "right")},
        "score_init": before["score"],
        "score_opt": after["score"],
    }
    out |= {k: v for k, v in (extra or {}).items() if k != "trunk"}
    out |= {
        "manipulability_deviation_init": before["manipulability_deviation"],
        "manipulability_deviation_opt": after["manipulability_deviation"],
        "cost_init": before["cost"],
        "cost_opt": after["cost"],
        "before": before,
        "after": after,
        "parameters": parameters,
        "cost_history": list(result.cost_history),
    }
    return out
