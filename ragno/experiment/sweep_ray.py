"""The sweep on a Ray cluster (`ragno sweep --ray ADDRESS`): one Ray task per case.

Each task runs `sweep_case.run_case` on whichever node Ray picks: a whole lockstep
stack there (router, gait, sim as processes), so a node needs this project installed as
on this one. Ray is the optional extra `cluster` (`pip install 'ragno[cluster]'`),
imported only here. ADDRESS is what `ray.init(address=...)` takes: `HOST:PORT` of a
cluster started with `ray start --head` (this machine or one it reaches), `ray://HOST:10001`
through Ray Client, or `local` for a Ray instance started here for the sweep alone.
"""

from __future__ import annotations

from collections.abc import Callable

from ragno.experiment import sweep_case
from ragno.experiment.sweep_spec import Case

CPUS_PER_CASE = 1.0  # Ray's CPU units a case takes: a stack uses ~1-1.5 cores while it walks
WAIT_S = 1.0  # how long ray.wait blocks before the loop looks again


class RayMissing(RuntimeError):
    pass


def _ray():
    try:
        import ray
    except ImportError:
        raise RayMissing(
            "--ray needs Ray, the optional extra `cluster`: pip install 'ragno[cluster]'"
        ) from None
    return ray


def run_on_ray(
    address: str,
    cases: list[Case],
    timeout,
    workers: int | None,
    on_done: Callable,
    retries: int = 0,
) -> None:
    """Every case as a Ray task, at most `workers` at once (None: as many as Ray schedules);
    `on_done(case, row)` as each ends. A task Ray itself loses is a failed row."""
    ray = _ray()
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(
            address=None if address == "local" else address,
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
        )
    try:
        task = ray.remote(num_cpus=CPUS_PER_CASE, max_retries=0)(_task)
        pending = list(cases)
        flying: dict = {}
        limit = workers or len(cases)
        while pending or flying:
            while pending and len(flying) < limit:
                c = pending.pop(0)
                flying[task.remote(c.text, c.id, timeout, retries)] = c
            ready, _ = ray.wait(list(flying), num_returns=1, timeout=WAIT_S)
            for ref in ready:
                case = flying.pop(ref)
                on_done(case, _get(ray, ref, case))
    finally:
        if started_here:
            ray.shutdown()


def _task(text: str, case_id: str, timeout, retries: int) -> dict:
    """Inside the Ray worker: the case in a temporary directory of that node."""
    return sweep_case.run_case_retrying(text, case_id, timeout, retries=retries)


def _get(ray, ref, case: Case) -> dict:
    try:
        return ray.get(ref)
    except Exception as exc:  # a RayError: the worker died, the node went away, ...
        return {
            "case": case.id,
            "status": sweep_case.FAILED,
            "error": f"ray: {type(exc).__name__}: {str(exc)[:300]}",
            "metrics": None,
        }
