"""Real-time scheduling of a node's process: ``SCHED_FIFO`` for every thread of it.

A 1 kHz loop over DDS is two hops per period, and each hop wakes a Fast DDS listener
thread and then the receiving executor. Under the default scheduler another process
can sit on the core for a whole time slice at either wake-up; under ``SCHED_FIFO`` a
runnable thread of the loop takes the core at once. That is how ros2_control runs its
control loop (``thread_priority``, default 50). No rclpy import here: the nodes call
``set_fifo_priority`` from ``node_diagnostics.spin_node`` once their participant and its
threads exist (threads created later inherit the policy of the thread that creates
them), and tests read the result back with ``thread_policies``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from adaptive_joint_ctrl.interface.parameters import MAX_REALTIME_PRIORITY as MAX_PRIORITY


def thread_ids(pid: int | str = "self") -> list[int]:
    """The ids of every thread of process ``pid`` (Linux ``/proc``)."""
    return sorted(int(entry.name) for entry in Path(f"/proc/{pid}/task").iterdir())


def thread_policies(pid: int | str = "self") -> dict[int, tuple[int, int]]:
    """``{thread id: (scheduling policy, real-time priority)}`` of process ``pid``.

    Threads that end while they are read are left out.
    """
    policies = {}
    for tid in thread_ids(pid):
        try:
            policies[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
        except ProcessLookupError:
            continue
    return policies


def refusal_text(priority: int, error: OSError) -> str:
    """Why ``SCHED_FIFO`` at ``priority`` was refused, and what grants it."""
    return (f"realtime_priority {priority}: SCHED_FIFO refused ({error.strerror}); the "
            f"process needs CAP_SYS_NICE or an RLIMIT_RTPRIO of at least {priority} "
            "(`ulimit -r`; a limits.conf line such as '@realtime - rtprio 98'), or set "
            "realtime_priority to 0")


def set_fifo_priority(priority: int, tids: Iterable[int] | None = None,
                      set_scheduler: Callable[[int, int, os.sched_param], None] | None = None
                      ) -> int:
    """Put every thread of this process (or of ``tids``) under ``SCHED_FIFO``.

    Parameters
    ----------
    priority : int
        Real-time priority, 1 to ``MAX_PRIORITY``.
    tids : iterable of int, optional
        Thread ids; every thread of this process by default.
    set_scheduler : callable, optional
        ``os.sched_setscheduler`` by default (a test double can stand in).

    Returns
    -------
    int
        How many threads were set (threads that ended meanwhile are skipped).

    Raises
    ------
    ValueError
        When ``priority`` is out of range, or the kernel refuses the policy: the message
        says what grants it. The kernel grants the policy to all of a process's threads
        or to none, so a refusal comes at the first thread and leaves nothing half-set.
    """
    if not 1 <= priority <= MAX_PRIORITY:
        raise ValueError(f"realtime_priority {priority} is outside 1 to {MAX_PRIORITY}")
    try:
        return _set_policy(os.SCHED_FIFO, priority, tids, set_scheduler)
    except PermissionError as error:
        raise ValueError(refusal_text(priority, error)) from error


def restore_default_policy() -> int:
    """Put every thread of this process back under ``SCHED_OTHER`` (the default
    scheduler), as after ``set_fifo_priority``; returns how many threads were set."""
    return _set_policy(os.SCHED_OTHER, 0)


def _set_policy(policy: int, priority: int, tids: Iterable[int] | None = None,
                set_scheduler: Callable[[int, int, os.sched_param], None] | None = None
                ) -> int:
    """``policy`` at ``priority`` for every thread of this process (or of ``tids``),
    skipping threads that ended meanwhile; returns how many were set."""
    set_scheduler = set_scheduler or os.sched_setscheduler
    count = 0
    for tid in thread_ids() if tids is None else tids:
        try:
            set_scheduler(tid, policy, os.sched_param(priority))
        except ProcessLookupError:
            continue
        count += 1
    return count


@contextmanager
def fifo_priority(priority: int) -> Iterator[int]:
    """This process under ``SCHED_FIFO`` at ``priority`` for the ``with`` block (child
    processes started in it inherit the policy), then back to the default scheduler.
    Raises ``ValueError`` as ``set_fifo_priority``; yields the number of threads set."""
    threads = set_fifo_priority(priority)
    try:
        yield threads
    finally:
        restore_default_policy()


def fifo_permitted(priority: int = 1) -> bool:
    """Whether a process may take ``SCHED_FIFO`` at ``priority`` here, asked of a child
    process so that this one never changes policy."""
    probe = f"import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param({priority}))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0
