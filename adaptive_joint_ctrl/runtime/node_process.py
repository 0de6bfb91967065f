"""A node's process: the body of every node's ``main``, and the workarounds for rclpy and
Fast DDS that it needs, each with its reason.
"""

from __future__ import annotations

import faulthandler
import gc
import os
import signal
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from contextlib import nullcontext
from typing import Any

from rclpy.node import Node

from adaptive_joint_ctrl.interface.parameters import realtime_priority_param
from adaptive_joint_ctrl.output.exit_status import ExitStatus, combined
from adaptive_joint_ctrl.runtime import scheduling
from adaptive_joint_ctrl.runtime.diagnostics import NodeDiagnostics
from adaptive_joint_ctrl.runtime.params import (
    declare,
    empty_params_file_refusal,
    first_declare_check,
    params_files,
    rcl_init_refusal,
    undeclared_overrides_refusal,
    unused_params_files_refusal,
)

TEAR_DOWN_LIMIT_S = 5.0
# The backstop of the watchdog thread, which needs the GIL: a tear-down hung in a C call
# that holds it (an rclpy destroy waiting on its own lock) starves that thread. Past this,
# faulthandler's C thread prints the stacks and ends the process with status 1.
TEAR_DOWN_BACKSTOP_S = TEAR_DOWN_LIMIT_S + 2.0


TEAR_DOWN_ABANDONED = "tear-down abandoned"


# Signals that end a node's spin cleanly: SIGINT (Ctrl-C, ros2 launch), SIGTERM (kill,
# timeout(1), the bring-up's parent-death signal) and SIGHUP (a closed terminal).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
# The DDS domain IDs Fast DDS can map to UDP ports (its default port mapping).
MAX_DOMAIN_ID = 232
HELP_OPTIONS = ("-h", "--help")
# rcl's logger: it logs its own line for a command line rcl_init refuses.
RCL_LOGGER = "rcl"


class RefusedConfiguration(Exception):
    """A node refused its configuration while it was built (a ``ValueError`` then)."""


class StopSignals:
    """Notes the stop signals instead of raising: the spin loop polls ``requested``.

    rclpy's own handlers shut the context down and then raise ``KeyboardInterrupt``
    wherever the main thread is; a second SIGINT (``ros2 launch`` forwards one) then
    landed inside the tear-down (``Service.destroy``) and the process died with -2.
    Here every signal only sets the flag, so the tear-down runs to its end.
    """

    def __init__(self) -> None:
        self.signum: int | None = None

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def __call__(self, signum: int, _frame: object) -> None:
        if self.signum is None:
            self.signum = signum

    def install(self) -> None:
        for signum in STOP_SIGNALS:
            signal.signal(signum, self)


def ignore_stop_signals() -> None:
    """Ignore the stop signals from here on: for a process whose work is done (a bag
    closed, nodes torn down) and that only exits now. The interpreter's finalization
    puts the default action back on every signal with a Python handler, so a late
    SIGINT would kill the process there; an ignored signal stays ignored."""
    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)


def domain_id_refusal(environ: Mapping[str, str] = os.environ) -> str:
    """Why ``ROS_DOMAIN_ID`` cannot be used, or an empty string (unset means 0)."""
    text = environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return ""
    if not text.isdigit() or int(text) > MAX_DOMAIN_ID:
        return (f"ROS_DOMAIN_ID={text!r} is not a DDS domain ID: use an integer from 0 to "
                f"{MAX_DOMAIN_ID}")
    return ""


def wants_help(args: Sequence[str] | None) -> bool:
    """Whether the command line asks for ``--help`` (``-h``) before its ROS arguments."""
    argv = list(sys.argv if args is None else args)[1:]
    if "--ros-args" in argv:
        argv = argv[:argv.index("--ros-args")]
    return any(arg in HELP_OPTIONS for arg in argv)


def node_help(executable: str, doc: str | None,
              sections: Mapping[str, Sequence[Any]]) -> str:
    """The ``--help`` text of a node executable: its usage, its module docstring ``doc``
    and, for each node it runs (``sections``: node name to its parameter specs), every
    parameter with its default, range or choices, and description."""
    lines = [f"usage: {executable} [--help] [--ros-args [-r __ns:=/NS] [-r __node:=NAME] "
             "[-p NAME:=VALUE ...] [--params-file FILE]]", "", (doc or "").strip()]
    for node, params in sections.items():
        lines += ["", f"parameters of {node} (-p NAME:=VALUE, or its params file section):"]
        for param in params:
            limits = [f"{word} {value:g}" for word, value in (
                ("min", getattr(param, "min_value", None)),
                ("max", getattr(param, "max_value", None))) if value is not None]
            if getattr(param, "choices", ()):
                limits.append("one of " + ", ".join(param.choices))
            bounds = f"; {'; '.join(limits)}" if limits else ""
            lines.append(f"  {param.name} (default {param.default!r}{bounds}): "
                         f"{param.description}")
    return "\n".join(lines).rstrip() + "\n"


def _answer_help(build: Callable[..., Any], args: Sequence[str] | None,
                 parameters: Callable[[], Mapping[str, Sequence[Any]]]) -> None:
    argv = list(sys.argv if args is None else args)
    module = sys.modules.get(getattr(build, "__module__", ""), None)
    sections = dict(parameters())
    for node in sections:
        sections[node] = (*sections[node], realtime_priority_param())
    sys.stdout.write(node_help(os.path.basename(argv[0]) if argv else "node",
                               getattr(module, "__doc__", ""), sections))
    sys.stdout.flush()


def run_status(nodes: Sequence[Node]) -> int:
    """The exit status of a process whose nodes ran: ``NODE_FAILED`` (or another failure
    of ``ExitStatus``) when a node ended a run it could not complete, said in one line
    each. A node says so in its ``run_failure``: ``(status, what happened)`` or None."""
    status = ExitStatus.OK
    for node in nodes:
        failure = getattr(node, "run_failure", None)
        if failure is None:
            continue
        code, what = failure
        node.get_logger().error(f"exit status {int(code)} ({ExitStatus(code).name}): {what}")
        status = combined(status, code)
    return status


def init_node_process(args: Sequence[str] | None, context: Any = None) -> None:
    """``rclpy.init`` for a node's process (``context``: the default one if None), after
    the check it would fail on with a long trace, ``ROS_DOMAIN_ID``, and an empty (0
    bytes) params file, which rcl would take as one that sets nothing.

    rcl parses each params file here, once, for every node of the process. A file it
    cannot parse (unreadable, binary, a YAML error, not node sections) is refused in one
    line that names it; rcl's own error log is held back, so that line is the only one.

    Raises
    ------
    ValueError
        With one line naming the variable, or the file and why (line and column).
    """
    import rclpy
    from rclpy.logging import LoggingSeverity, get_logger_level, set_logger_level
    from rclpy.signals import SignalHandlerOptions

    argv = list(sys.argv if args is None else args)
    refused = domain_id_refusal() or empty_params_file_refusal(argv)
    if refused:
        raise ValueError(refused)
    level = get_logger_level(RCL_LOGGER)
    set_logger_level(RCL_LOGGER, LoggingSeverity.FATAL)
    try:
        rclpy.init(args=argv, context=context, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:  # noqa: BLE001 - rcl's parse errors are RCLError
        raise ValueError(rcl_init_refusal(argv, error)) from None
    finally:
        # A --log-level for rcl, applied by rclpy.init, stays.
        if get_logger_level(RCL_LOGGER) == LoggingSeverity.FATAL:
            set_logger_level(RCL_LOGGER, level)


def spin_node(build: Callable[[], Node], args: list[str] | None = None,
              parameters: Callable[[], Mapping[str, Sequence[Any]]] = dict) -> int:
    """The body of every node's ``main``: ``spin_nodes`` with one node."""
    if wants_help(args):
        _answer_help(build, args, parameters)
        return 0
    return spin_nodes(lambda: [build()], args, one_node=True)


def spin_nodes(build: Callable[[], Sequence[Node]], args: list[str] | None = None,
               parameters: Callable[[], Mapping[str, Sequence[Any]]] = dict,
               one_node: bool = False) -> int:
    """The body of a node process's ``main``: init, build its nodes, spin them on one
    ``EventsExecutor``, shut down in ``finally``.

    ``--help`` (``-h``) prints the usage, the docstring of ``build``'s module and the
    parameters of each node (``parameters()``: node name to its specs) and exits 0
    without starting a node. It declares ``realtime_priority`` on each node
    (``apply_realtime_priority``). A node that refuses its configuration while it is
    built (``ValueError``: a parameter, the params file, ``ROS_DOMAIN_ID``) logs why in one
    line and the process exits with status 2, as does a process whose params files set no
    parameter of any of its nodes (``refuse_unused_params_files``; with ``one_node``,
    checked at the node's first ``declare``, before it logs anything). An exception of
    a callback later is a bug (a traceback, status 1). SIGINT, SIGTERM and SIGHUP end the
    spin cleanly, however many arrive (``StopSignals``): status 0, or the failure of a run
    a node could not complete (``run_status``). ``build`` destroys what it built before it
    raises.
    It ends the process itself once the executor existed (see the comment there), so
    call it only as a process's entry point. A tear-down that hangs is abandoned after
    ``TEAR_DOWN_LIMIT_S`` with every thread's stack on stderr (``_bound_tear_down``), or,
    if it holds the GIL, after ``TEAR_DOWN_BACKSTOP_S`` with status 1; SIGUSR1 prints
    the stacks at any time.
    """
    import rclpy
    import rclpy.experimental
    from rclpy.executors import ExternalShutdownException

    if wants_help(args):
        _answer_help(build, args, parameters)
        return 0
    stop = StopSignals()
    stop.install()
    try:
        init_node_process(args)
    except ValueError as error:
        print(f"[FATAL] refused configuration: {error}", file=sys.stderr)
        return 2
    # `kill -USR1 <pid>` prints every thread's stack: what a hung node is doing.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    nodes: list[Node] = []
    executor = None
    status = 0
    stopping, torn_down = threading.Event(), threading.Event()
    threading.Thread(target=_bound_tear_down,
                     args=(stopping, torn_down, TEAR_DOWN_LIMIT_S, lambda: status),
                     name="tear_down_watchdog", daemon=True).start()
    try:
        try:
            nodes = _build_checked(build, args, one_node)
            apply_realtime_priority(nodes)
            refuse_undeclared_parameters(nodes)
        except ValueError as error:
            raise RefusedConfiguration(str(error)) from None
        freeze_start_up_objects()
        executor = rclpy.experimental.EventsExecutor()
        for node in nodes:
            executor.add_node(node)
        # EventsExecutor.spin() of rclpy 7.1.6 busy-waits without serving timers,
        # services or signals here; a spin_once loop does all three. spin_once raises
        # ExternalShutdownException on a context shut down before or during it, so the
        # loop does not ask rclpy.ok() too: 1.5 us an event, ~7 events a lockstep step.
        while not stop.requested:
            executor.spin_once(timeout_sec=0.1)
        status = run_status(nodes)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RefusedConfiguration as error:
        if not stop.requested:
            rclpy.logging.get_logger("startup").fatal(f"refused configuration: {error}")
            status = 2
    except Exception:  # noqa: BLE001 - see below
        if rclpy.ok() and not stop.requested:
            raise
        # The context was shut down in the middle of an rclpy call, which then fails on
        # the invalid context: that is a clean stop.
    finally:
        stopping.set()
        faulthandler.dump_traceback_later(TEAR_DOWN_BACKSTOP_S, exit=True)
        _tear_down(executor, nodes)
        faulthandler.cancel_dump_traceback_later()
        torn_down.set()
    if executor is not None:
        # A signal that lands while the node is being added leaves callbacks registered,
        # and destroying the EventsExecutor then aborts the process. Everything is shut
        # down by now, so leave without running its destructor.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    ignore_stop_signals()
    return status


def freeze_start_up_objects() -> None:
    """Move every object of the start-up (imports, the node) out of the collector's reach.

    Python's cyclic collector scans its young and middle generations every few hundred
    allocations. Without this, the first middle-generation collection after start-up still
    walked the objects the start-up had left there: 0.8 to 1.1 ms in the plant, one missed
    1 kHz deadline per run, at the same step every time (docs/performance.md). Frozen objects are
    never scanned again; what the loop allocates later is still collected.
    """
    gc.collect()
    gc.freeze()


def apply_realtime_priority(nodes: Sequence[Node]) -> int:
    """Declare ``realtime_priority`` on each of ``nodes`` and apply the highest to the
    whole process: its threads serve every node, so they share one policy.

    Returns the priority (0: the default scheduler was kept). Raises ``ValueError`` with
    the reason when the kernel refuses it: a node asked to run real-time does not start
    without it.
    """
    declared = {node: declare(node, (realtime_priority_param(),))["realtime_priority"]
                for node in nodes}
    priority = max(declared.values(), default=0)
    if priority:
        threads = scheduling.set_fifo_priority(priority)
        owner = max(declared, key=declared.get)
        shared = f" (for its {len(nodes)} nodes)" if len(nodes) > 1 else ""
        owner.get_logger().info(f"SCHED_FIFO priority {priority} on all {threads} threads "
                                f"of this process{shared}")
    for node in nodes:
        diagnostics = getattr(node, "diagnostics", None)
        if isinstance(diagnostics, NodeDiagnostics):
            diagnostics.set_value("realtime_priority", priority)
    return priority


def _build_checked(build: Callable[[], Sequence[Node]], args: Sequence[str] | None,
                   one_node: bool) -> list[Node]:
    """``build()``, with the params files refused that set nothing for its nodes."""
    files = params_files(sys.argv if args is None else args)
    early = first_declare_check(lambda node: unused_params_files_refusal([node], files))
    with early if one_node else nullcontext():
        nodes = list(build())
    refuse_unused_params_files(nodes, files)
    return nodes


def refuse_unused_params_files(nodes: Sequence[Node], files: Sequence[str]) -> None:
    """Refuse params ``files`` that set no parameter of any of ``nodes``: rcl takes an
    empty file, a plain scalar or other nodes' sections, and the nodes would start on
    their defaults.

    Raises
    ------
    ValueError
        Naming the file, the nodes and why (``unused_params_files_refusal``).
    """
    refused = unused_params_files_refusal(nodes, files)
    if refused:
        raise ValueError(refused)


def refuse_undeclared_parameters(nodes: Sequence[Node]) -> None:
    """Refuse a node's parameter that it does not declare (a misspelled key of its
    params-file section or a ``-p``): rclpy would drop it, and the node would run on
    the default instead.

    Raises
    ------
    ValueError
        Naming the node, the parameter and the nearest declared one.
    """
    for node in nodes:
        refused = undeclared_overrides_refusal(node)
        if refused:
            raise ValueError(refused)


def _bound_tear_down(stopping: threading.Event, torn_down: threading.Event,
                     limit_s: float, status: Callable[[], int]) -> None:
    """Once the spin has ended (``stopping``), give the tear-down ``limit_s``; past
    that, print every thread's stack and end the process with ``status()``.

    A node whose tear-down hung ignored every later signal (rclpy's handlers stay
    installed) and was killed with nothing on record; this way it stops on time and
    says where it hung.
    """
    stopping.wait()
    if torn_down.wait(limit_s):
        return
    sys.stderr.write(f"[ERROR] {TEAR_DOWN_ABANDONED}: not done {limit_s} s after the spin "
                     "ended; exiting without it. Threads:\n")
    faulthandler.dump_traceback(all_threads=True)
    sys.stderr.flush()
    os._exit(status())


def _tear_down(executor: object, nodes: Sequence[Node]) -> None:
    """Executor first, then nodes, then context: the EventsExecutor aborts the process if
    it is destroyed while a node's callbacks are still registered with it."""
    import rclpy

    try:
        release_nodes(executor, nodes)
        rclpy.try_shutdown()
    except Exception:  # noqa: BLE001 - see below
        if rclpy.ok():
            raise


def release_nodes(executor: object, nodes: Sequence[Node]) -> None:
    """Take ``nodes`` off ``executor`` (may be None), shut it down, destroy the nodes.

    Their timers are cancelled first, so no timer event is in flight while the executor
    lets go: the EventsExecutor aborts the process if it is destroyed while a node's
    callbacks are still registered with it.
    """
    for node in nodes:
        for timer in list(node.timers):
            timer.cancel()
        if executor is not None:
            executor.remove_node(node)
    if executor is not None:
        executor.shutdown()
    for node in nodes:
        node.destroy_node()


def release_context(context: object, executor: object = None,
                    nodes: Sequence[Node] = ()) -> None:
    """End a context made in a process that goes on (the bring-up, a test): its nodes,
    the executor, then the context and its DDS participant.

    ``rclpy.try_shutdown`` alone leaves the participant alive until every node on it is
    destroyed: its readers stay matched to the next run's publishers in the same domain
    and slow that run down (docs/performance.md, "Measured design choices").
    """
    release_nodes(executor, nodes)
    context.try_shutdown()
    context.destroy()
