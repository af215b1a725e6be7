"""Where the work over many recordings runs: one process (``local``, the default) or a
Ray cluster (``ray``, the ``ray`` extra), chosen by name from :data:`EXECUTORS`.

    executor = create_executor("ray", address="auto")
    for outcome in executor.run(run_job, jobs, TaskResources(num_cpus=1)):
        ...

Each job is a small picklable record naming paths every node sees; the task reads its
inputs and writes its outputs itself, so no frames travel between processes. The VLM
request budget (:mod:`readtheroom.executors.budget`) is shared by every task the
executor runs, one process or a whole cluster.
"""

from readtheroom.executors.base import (
    EXECUTORS,
    Executor,
    ExecutorOptions,
    TaskOutcome,
    TaskResources,
    create_executor,
    run_task,
)
from readtheroom.executors.budget import (
    RequestGate,
    TokenBudget,
    current_gate,
    install_gate,
    local_budget,
)
from readtheroom.executors.resume import BatchFailedError, ResumedBatch, run_resumable

__all__ = [
    "EXECUTORS",
    "BatchFailedError",
    "Executor",
    "ExecutorOptions",
    "RequestGate",
    "ResumedBatch",
    "TaskOutcome",
    "TaskResources",
    "TokenBudget",
    "create_executor",
    "current_gate",
    "install_gate",
    "local_budget",
    "run_resumable",
    "run_task",
]
