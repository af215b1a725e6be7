"""``local``: every task in this process, one after the other, in the order given:
what ``run`` did before executors existed, and the default."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TypeVar

from readtheroom.executors.base import (
    EXECUTORS,
    ExecutorOptions,
    Jobs,
    TaskOutcome,
    TaskResources,
    run_task,
)
from readtheroom.executors.budget import local_budget

J = TypeVar("J")
R = TypeVar("R")


@dataclass(frozen=True)
class LocalOptions(ExecutorOptions):
    pass


@EXECUTORS.register("local", options=LocalOptions)
class LocalExecutor:
    name = "local"
    distributed = False

    def __init__(self, options: LocalOptions | None = None) -> None:
        self.options = options or LocalOptions()

    def run(
        self, fn: Callable[[J], R], jobs: Jobs[J], resources: TaskResources | None = None
    ) -> Iterator[TaskOutcome[R]]:
        with local_budget(self.options.vlm_requests_per_min):
            for key, job in jobs:
                yield run_task(fn, key, job)

    def close(self) -> None:
        return None
