"""Declaring a node's parameters from their specs, with descriptors (type, description,
range, choices) that ``ros2 param describe`` shows and rclpy enforces; refusing a
params file's or command line's parameters that the node does not declare; and saying in
one line why rcl refused a params file or why one sets nothing.
"""

from __future__ import annotations

import os
import re
import weakref
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from adaptive_joint_ctrl.core.params import ParameterSpec, forms, unknown_names_refusal

_RANGES = {"floating_point_range": lambda lo, hi: FloatingPointRange(
               from_value=float(lo), to_value=float(hi), step=0.0),
           "integer_range": lambda lo, hi: IntegerRange(
               from_value=int(lo), to_value=int(hi), step=1)}


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """A descriptor with the type, description, range and choices of ``spec``."""
    form = forms(spec)
    desc = ParameterDescriptor(name=spec.name, type=getattr(ParameterType, form.ros_type),
                               description=spec.description, read_only=spec.read_only,
                               additional_constraints=form.constraints)
    if form.ros_range is not None:
        kind, low, high = form.ros_range
        setattr(desc, kind, [_RANGES[kind](low, high)])
    return desc


def declare(node: Node, params: Iterable[ParameterSpec]) -> dict[str, Any]:
    """Declare every parameter (params-file overrides apply) and return their values.

    rclpy refuses a value of the wrong type or out of range by the descriptor; what a
    descriptor cannot state (``ParameterSpec.descriptor_gap_refusal``) is checked here.

    Raises
    ------
    ValueError
        When a value from the params file or command line is refused (start-up fails).
    """
    _run_first_declare_checks(node)
    values = {}
    for spec in params:
        try:
            value = node.declare_parameter(spec.name, spec.default, descriptor(spec)).value
        except ParameterException as error:  # rclpy's own range and type checks
            raise ValueError(f"parameter {spec.name}: {error}") from error
        reason = spec.descriptor_gap_refusal(value)
        if reason:
            raise ValueError(f"parameter {spec.name}: {reason}")
        values[spec.name] = value
    return values


# The checks a node process runs on each node it builds, at the node's first ``declare``:
# before the node has done anything else, so that a refusal is its process's only line.
_FIRST_DECLARE_CHECKS: list[Callable[[Node], str]] = []
_CHECKED_NODES: weakref.WeakSet = weakref.WeakSet()


@contextmanager
def first_declare_check(refusal: Callable[[Node], str]) -> Iterator[None]:
    """While in this context, ``declare`` refuses (``ValueError``) a node for which
    ``refusal(node)``, run once at its first ``declare``, gives a reason."""
    _FIRST_DECLARE_CHECKS.append(refusal)
    try:
        yield
    finally:
        _FIRST_DECLARE_CHECKS.remove(refusal)


def _run_first_declare_checks(node: Node) -> None:
    if not _FIRST_DECLARE_CHECKS or node in _CHECKED_NODES:
        return
    _CHECKED_NODES.add(node)
    for refusal in tuple(_FIRST_DECLARE_CHECKS):
        reason = refusal(node)
        if reason:
            raise ValueError(reason)


def undeclared_overrides_refusal(node: Node) -> str:
    """The parameters given to ``node`` (its params-file section, ``-p``) that it does
    not declare, with the nearest declared name each, in one line; ``""`` if none.

    rclpy drops them silently, so a misspelled ``p_2`` would start the node on its
    default. Call it once the node has declared every parameter.
    """
    # rclpy keeps the node's overrides (its sections of every params file and the -p
    # arguments, matched to its name by rcl) only in this attribute.
    given = list(getattr(node, "_parameter_overrides", {}))
    unknown = [name for name in given if not node.has_parameter(name)]
    if not unknown:
        return ""
    declared = list(node.list_parameters([], 0).names)
    return f"{node.get_fully_qualified_name()}: " + unknown_names_refusal(unknown, declared)


# --- params files --------------------------------------------------------------------
# rcl parses every --params-file once, in rclpy.init, and gives each node its sections
# as the node's overrides. The functions below read a file again only to say why rcl
# refused it or why it gave a node nothing: never on the way to a running node.

PARAMS_FILE_OPTION = "--params-file"
# What follows "Error: " in rcl's refusal of a params file, before its source locations.
_RCL_REASON = re.compile(r"Error: (.*?)(?:, at [^,]+:\d+)*$")


def params_files(argv: Sequence[str]) -> list[str]:
    """The files of the ``--params-file`` options of ``argv``, in their order."""
    argv = list(argv)
    return [argv[i + 1] for i, arg in enumerate(argv[:-1]) if arg == PARAMS_FILE_OPTION]


def empty_params_file_refusal(argv: Sequence[str]) -> str:
    """The first params file of ``argv`` that is empty (0 bytes), named, or ``""``.

    rcl takes an empty file as one that sets nothing, and beside another file that sets
    something nothing would tell; its size says so without parsing it.
    """
    for path in params_files(argv):
        try:
            empty = os.stat(path).st_size == 0
        except OSError:
            continue  # rcl refuses it: rcl_init_refusal says why
        if empty and os.path.isfile(path):
            return f"params file {path}: it is empty: it sets no parameter"
    return ""


def rcl_init_refusal(argv: Sequence[str], error: BaseException) -> str:
    """One line for the refusal of ``rclpy.init`` on ``argv``: the params file rcl could
    not parse, named, and why (read again here to say where); else rcl's own reason."""
    text = (str(error).splitlines() or [type(error).__name__])[0]
    for path in params_files(argv):
        if f"'{PARAMS_FILE_OPTION} {path}'" in text:
            reason = params_file_problem(path)[0]
            if not reason:
                found = _RCL_REASON.search(text)
                reason = found.group(1) if found else text
            return f"params file {path}: {reason}"
    return f"rclpy.init refused the command line: {text}"


def unused_params_files_refusal(nodes: Sequence[Node], files: Sequence[str]) -> str:
    """Why the params ``files`` of a process set nothing for any of its ``nodes``, in one
    line naming the file and the nodes; ``""`` if one of them got a parameter.

    rcl takes an empty file, a plain scalar or a file of other nodes' sections, and the
    nodes would run on their defaults. A node's overrides are what rcl matched to it
    from every params file and ``-p``: a ``-p`` alone thus satisfies this check.
    """
    if not files or any(getattr(node, "_parameter_overrides", {}) for node in nodes):
        return ""
    names = ", ".join(node.get_fully_qualified_name() for node in nodes)
    for path in files:
        reason, sections = params_file_problem(path)
        if reason:
            return f"params file {path}: {reason} (node {names})"
        if sections:
            listed = ", ".join(sections)
            return (f"params file {path}: it sets no parameter of {names} (its sections: "
                    f"{listed:.120})")
    return f"params file {', '.join(files)}: it sets no parameter of {names}"


def params_file_problem(path: str) -> tuple[str, list[str]]:
    """Why the params file ``path`` cannot set a parameter (unreadable, not UTF-8, empty,
    a YAML error with its line and column, not node sections), or ``""``; and the names
    of its sections. Only for a refusal's message: it reads and parses the file."""
    import yaml

    try:
        with open(path, encoding="utf-8") as stream:
            content = yaml.safe_load(stream)
    except OSError as error:
        return error.strerror or str(error), []
    except UnicodeDecodeError:
        return "not a text file (UTF-8 YAML)", []
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        return f"{where}YAML syntax error: {problem}", []
    problem = params_file_shape_problem(content)
    return problem, [] if problem else [str(key) for key in content]


def params_file_shape_problem(content: object) -> str:
    """Why a parsed params file sets no parameter, or ``""``: it must map node names
    to sections that hold ``ros__parameters``."""
    if content is None:
        return "it is empty: it sets no parameter"
    if not isinstance(content, Mapping) or not content:
        return ("it must map node names to their ros__parameters "
                f"(/**/plant_sim: {{ros__parameters: {{...}}}}), got {content!r:.60}")
    for node, section in content.items():
        if not _sets_parameters(section):
            return f"section {node!r} holds no ros__parameters mapping"
    return ""


def _sets_parameters(section: object) -> bool:
    """A node's section holds ``ros__parameters``; a namespace's (``arm1: {plant_sim:
    ...}``) holds such sections."""
    if not isinstance(section, Mapping) or not section:
        return False
    if "ros__parameters" in section:
        return isinstance(section["ros__parameters"], Mapping)
    return all(_sets_parameters(inner) for inner in section.values())
