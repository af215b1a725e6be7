"""The executor Protocol, its registry, and what every executor shares: the task record
(:class:`TaskOutcome`), the resources a task asks for, and :func:`run_task`, which turns
whatever a task raised into plain data before it leaves the worker."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

from readtheroom.errors import ConfigError, ReadTheRoomError
from readtheroom.options import PluginOptions, option
from readtheroom.registry import Registry

log = logging.getLogger(__name__)
J = TypeVar("J")
R = TypeVar("R")

#: What an executor is given: ``(key, job)`` pairs, a key naming its job in the outcomes.
Jobs = Sequence[tuple[str, J]]


@dataclass(frozen=True)
class TaskResources:
    """What one task asks of the node it runs on (Ray schedules by it; local ignores it)."""

    num_cpus: float = 1.0
    num_gpus: float = 0.0


@dataclass(frozen=True)
class TaskOutcome(Generic[R]):
    """One task's end: its ``result``, or ``error`` as one line. ``config_error`` marks a
    bad option or key, which fails every task alike: the caller stops at the first."""

    key: str
    result: R | None = None
    error: str | None = None
    config_error: bool = False

    @property
    def ok(self) -> bool:
        return self.error is None


class Executor(Protocol):
    """``run(fn, jobs, resources)`` calls ``fn(job)`` once per ``(key, job)`` and yields
    the outcomes as tasks finish (in any order). ``fn`` must be a module-level function
    and each job picklable: a remote executor ships them to other processes. Closing the
    iterator early cancels the tasks not yet finished. ``distributed``: tasks may run on
    other machines (their files must be on storage every node sees, their caches safe
    there)."""

    name: str
    distributed: bool

    def run(
        self, fn: Callable[[J], R], jobs: Jobs[J], resources: TaskResources | None = None
    ) -> Iterator[TaskOutcome[R]]: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class ExecutorOptions(PluginOptions):
    """What every executor shares (the CLI gives each one flag)."""

    vlm_requests_per_min: float | None = option(
        None,
        "VLM requests per minute across every task (the provider's quota; 429 Retry-After "
        "pauses them all); default: no limit",
        min=0.001,
    )


# Every module of this package registers its executor as it is imported.
EXECUTORS: Registry[Executor] = Registry("executor", discover="readtheroom.executors")

DEFAULT_EXECUTOR = "local"


def create_executor(name: str, **options: object) -> Executor:
    """An executor by name, built from its validated options (a bad one: ConfigError)."""
    return EXECUTORS.create(name, **options)


def one_line(err: BaseException) -> str:
    """Our errors are one line already; anyone else's (a bug, a library's) is named."""
    if isinstance(err, ReadTheRoomError):
        return str(err)
    first = str(err).strip().splitlines()
    return f"{type(err).__name__}: {first[0] if first else 'no message'}"


def run_task(fn: Callable[[J], R], key: str, job: J) -> TaskOutcome[R]:
    """``fn(job)`` as a :class:`TaskOutcome`: an exception becomes its one line here, in
    the worker, so nothing unpicklable (a traceback, a library's error) crosses back."""
    try:
        return TaskOutcome(key, result=fn(job))
    except ConfigError as err:
        return TaskOutcome(key, error=one_line(err), config_error=True)
    except Exception as err:  # one bad recording (even a bug) must not end the batch
        log.debug("task %s failed", key, exc_info=True)
        return TaskOutcome(key, error=one_line(err))
