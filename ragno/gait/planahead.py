"""The climb plan's next step searched off the tick: in real time the gait keeps ticking.

A step of the climb plan (`stepplan.next_actions`) is a few milliseconds on most steps
and seconds on a high step's turned searches (`climbturn`). In real time the gait must
keep its tick meanwhile (the state, the commands, a stop), so the search runs in a worker
thread on copies of the plan's state and the climb sequence holds the robot still (all
six feet down, the body where it is) until the answer is there. In lockstep and on a
perfect robot the search runs in the tick, so a run repeats to the bit whatever the load.
"""

from __future__ import annotations

import copy
import threading

import numpy as np

from ragno.gait import stepplan as sp

PENDING = object()  # `NextStep.get`: the search is still running


class NextStep:
    """One search of the plan's next actions at a time, in the tick or in a thread."""

    def __init__(self) -> None:
        self._thread: threading.Thread | None = None
        self._answer: list = []

    @property
    def running(self) -> bool:
        return self._thread is not None

    def get(self, pose, feet_c, edge: sp.Edge, background: bool):
        """`stepplan.next_actions` from this state, or PENDING while a search started in
        the background (by this call or an earlier one) is still running."""
        if self._thread is None:
            if not background:
                return sp.next_actions(pose, feet_c, edge)
            args = (np.array(pose, float), np.array(feet_c, float), copy.deepcopy(edge))
            self._answer = []
            self._thread = threading.Thread(
                target=self._search, args=args, name="climb-plan", daemon=True
            )
            self._thread.start()
        if self._thread.is_alive():
            return PENDING
        self._thread = None
        if isinstance(self._answer[0], Exception):
            raise self._answer[0]
        return self._answer[0]

    def _search(self, pose, feet_c, edge) -> None:
        try:
            self._answer.append(sp.next_actions(pose, feet_c, edge))
        except Exception as e:  # raised in the tick that asks for the answer
            self._answer.append(e)
