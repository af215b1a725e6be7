"""``ray``: one Ray task per job, on a local Ray instance or a cluster (the ``ray`` extra).

``address=None`` starts a local instance with this machine's CPUs (or ``num_cpus``);
``auto`` joins the cluster ``ray start`` runs on this machine; ``HOST:6379`` or
``ray://HOST:10001`` another one (docs/scale.md). A driver already connected (a test, a
notebook) is reused and left connected.

A task asks for the job's CPUs (and GPUs); a worker that dies (killed, out of memory, a
node lost) has its task run again, up to ``max_retries`` times, which is why a task must
be idempotent: write its outputs atomically and mark them done last. The VLM request
budget lives in one named actor (:data:`BUDGET_ACTOR`), so every task of every node
shares one quota and one Retry-After pause.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, TypeVar

from readtheroom.errors import ConfigError, MissingExtraError
from readtheroom.executors.base import (
    EXECUTORS,
    ExecutorOptions,
    Jobs,
    TaskOutcome,
    TaskResources,
    run_task,
)
from readtheroom.executors.budget import TokenBudget, install_gate
from readtheroom.options import option

log = logging.getLogger(__name__)
J = TypeVar("J")
R = TypeVar("R")

NAMESPACE = "readtheroom"
BUDGET_ACTOR = "readtheroom-vlm-budget"
#: How long a local instance may take to start, over all its tries (Ray gives each 30 s).
START_TIMEOUT_S = 120.0
AGENT_START_TIMEOUT_MS = 120_000


@dataclass(frozen=True)
class RayOptions(ExecutorOptions):
    address: str | None = option(
        None,
        "Ray cluster to run on: auto (the one `ray start` runs here), HOST:6379 or "
        "ray://HOST:10001; default: a local Ray instance",
    )
    num_cpus: int | None = option(
        None, "CPUs of a local Ray instance (default: all of this machine's)", min=1
    )
    max_retries: int = option(3, "times a task whose worker died is run again", min=0)
    start_timeout_s: float = option(
        START_TIMEOUT_S,
        "seconds a local Ray instance may take to start, over all its tries (Ray waits "
        "30 s per try for its node; a loaded machine can miss that)",
        min=1.0,
    )


class BudgetActor:
    """The cluster's :class:`TokenBudget`, as a Ray actor (one per cluster, by name)."""

    def __init__(self, requests_per_min: float) -> None:
        self.budget = TokenBudget(requests_per_min)

    def reserve(self, n: int = 1) -> float:
        return self.budget.reserve(n)

    def pause(self, seconds: float) -> None:
        self.budget.pause(seconds)

    def granted(self) -> int:
        return self.budget.granted


class ActorGate:
    """A request gate over the budget actor: the actor says how long to wait, the task
    sleeps on its own clock (no clocks compared across nodes)."""

    def __init__(self, actor: Any) -> None:
        self.actor = actor

    async def acquire(self) -> None:
        wait = await self.actor.reserve.remote(1)
        if wait > 0:
            await asyncio.sleep(wait)

    def retry_after(self, seconds: float) -> None:
        self.actor.pause.remote(seconds)  # fire and forget: the next reserve sees it


def ray_task(fn: Callable[[J], R], key: str, job: J, budget: Any | None) -> TaskOutcome[R]:
    """What runs on a worker: the job under the cluster's request budget."""
    previous = install_gate(ActorGate(budget) if budget is not None else None)
    try:
        return run_task(fn, key, job)
    finally:
        install_gate(previous)


def connect(
    address: str | None = None,
    num_cpus: int | None = None,
    start_timeout_s: float = START_TIMEOUT_S,
    *,
    clock: Callable[[], float] = time.monotonic,
) -> bool:
    """Connect this process to Ray: to the cluster at ``address``, or to a new local
    instance (``num_cpus``, default all); True when this call made the connection (and
    so should end it), False when one was there already.

    Ray's driver gives a new node a fixed 30 s to register (not configurable), which a
    loaded machine can miss; the processes it started are stopped and the start tried
    again until ``start_timeout_s`` has passed since the first try. A first try that
    works costs nothing more. A cluster's address is tried once."""
    ray = _import_ray()
    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {
        "namespace": NAMESPACE,
        "include_dashboard": False,
        "logging_level": logging.WARNING,
    }
    if address is None:
        kwargs["num_cpus"] = num_cpus
        # The raylet waits for its agents (Python processes) to start; on a loaded
        # machine they take longer than the 30 s it allows by default.
        kwargs["_system_config"] = {"agent_register_timeout_ms": AGENT_START_TIMEOUT_MS}
    else:
        kwargs["address"] = address
    where = address or "a local Ray instance"
    deadline = clock() + start_timeout_s
    tries = 0
    while True:
        tries += 1
        try:
            ray.init(**kwargs)
            return True
        except Exception as err:  # ConnectionError, a start-up timeout: Ray's own types
            ray.shutdown()
            first = str(err).strip().splitlines()
            reason = first[0] if first else type(err).__name__
            if address is None and clock() < deadline:
                log.warning("%s did not start (%s); trying again", where, reason)
                continue
            if address is None:
                raise ConfigError(
                    f"--executor ray: a local Ray instance did not start in "
                    f"{start_timeout_s:g} s ({tries} tries; last: {reason}); the machine may "
                    "be loaded: raise --ray-start-timeout, or start one with `ray start "
                    "--head` and pass --ray-address auto"
                ) from err
            raise ConfigError(
                f"--executor ray: cannot reach {where} ({reason}); check --ray-address, "
                "or start a cluster with `ray start --head`"
            ) from err


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as err:
        raise MissingExtraError("--executor ray", "ray", "ray") from err
    return ray


@EXECUTORS.register("ray", options=RayOptions, extra="ray", requires=("ray",))
class RayExecutor:
    name = "ray"
    distributed = True

    def __init__(self, options: RayOptions | None = None) -> None:
        self.options = options or RayOptions()
        self._ray = _import_ray()
        self._owns_connection = False

    def _connect(self) -> None:
        made = connect(self.options.address, self.options.num_cpus, self.options.start_timeout_s)
        self._owns_connection = self._owns_connection or made

    def _budget(self) -> Any | None:
        rate = self.options.vlm_requests_per_min
        if not rate:
            return None
        actor = self._ray.remote(num_cpus=0)(BudgetActor)
        return actor.options(name=BUDGET_ACTOR, namespace=NAMESPACE, get_if_exists=True).remote(
            rate
        )

    def run(
        self, fn: Callable[[J], R], jobs: Jobs[J], resources: TaskResources | None = None
    ) -> Iterator[TaskOutcome[R]]:
        if not jobs:
            return
        self._connect()
        ray = self._ray
        budget = self._budget()
        resources = resources or TaskResources()
        task = ray.remote(ray_task).options(
            num_cpus=resources.num_cpus,
            num_gpus=resources.num_gpus,
            max_retries=self.options.max_retries,
        )
        keys = {task.remote(fn, key, job, budget): key for key, job in jobs}
        pending = list(keys)
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                yield self._outcome(ready[0], keys[ready[0]])
        finally:
            for ref in pending:  # the caller stopped early (a config error): cancel the rest
                ray.cancel(ref, force=True)

    def _outcome(self, ref: Any, key: str) -> TaskOutcome[Any]:
        try:
            outcome: TaskOutcome[Any] = self._ray.get(ref)
        except self._ray.exceptions.RayError as err:  # the task's retries are spent
            first = str(err).strip().splitlines()
            return TaskOutcome(
                key,
                error=f"Ray task failed after {self.options.max_retries} retries "
                f"({type(err).__name__}: {first[0] if first else 'no message'})",
            )
        return outcome

    def close(self) -> None:
        if self._owns_connection and self._ray.is_initialized():
            self._ray.shutdown()
        self._owns_connection = False
