"""How an episode is scored (docs/protocol.md, Success).

The headline success of an episode is the task's final check — the paper counts a trial a success
when the task is done, in whatever order its stages were reached. A task whose definition includes
the order of its stages (``SIDTaskEnv.success_in_order``: multi_pnp_box's objects go into the box in
a predefined order) is scored in stage order instead. Per-stage success and Average Length always
count stages in order (CALVIN), beside it.

A record says how it was scored (``scoring``). Records made before the headline followed the final
check hold the in-order success in ``success`` and the final check in ``final_state_success``;
:func:`normalise` gives them the same fields a new record has, so every reader sees one rule.
"""

from __future__ import annotations

from functools import cache

FINAL_STATE = "final-state"  # success = the task's final check held
IN_ORDER = "in-order"  # success = every stage credited in order and the final check held


@cache
def scoring_for(task: str) -> str:
    """The scoring rule of ``task``; a task this code does not know (a plugin's) is scored by its final check."""
    import tasks

    try:
        ordered = bool(getattr(tasks.get_task(task).env_cls, "success_in_order", False))
    except KeyError:
        ordered = False
    return IN_ORDER if ordered else FINAL_STATE


def normalise(rec: dict) -> dict:
    """``rec`` with ``success`` = its headline success, ``in_order_success`` and ``scoring`` set; a
    record that already says how it was scored is returned as it is."""
    if "scoring" in rec:
        return rec
    out = dict(rec)
    out["in_order_success"] = bool(rec["success"])
    if "final_state_success" not in rec:  # older than the final-state field: only the in-order rule is known
        out["scoring"] = IN_ORDER
        return out
    out["scoring"] = scoring_for(rec["task"])
    if out["scoring"] == FINAL_STATE:
        out["success"] = bool(rec["final_state_success"])
    return out
