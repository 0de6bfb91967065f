"""The Fast DDS profile the bring-up gives its processes, and its environment.

Fast DDS reads an XML profile named by ``FASTRTPS_DEFAULT_PROFILES_FILE``; the bring-up
writes one that shortens two of Fast DDS's 3 s defaults (the reasons are at
``child_environment`` and ``profile_for_first_participant``), unless the user has a
profile of their own or another RMW.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

# The children's writers ask their readers for acknowledgements this often, ns
# (child_environment).
HEARTBEAT_PERIOD_NS = 100_000_000


# The variable that names Fast DDS's XML profile file, and the file it reads from the
# working directory when the variable is unset.
PROFILES_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"


USER_PROFILES_FILE = "DEFAULT_FASTRTPS_PROFILES.xml"


# The children's participants announce themselves this often, ns (child_environment).
ANNOUNCEMENT_PERIOD_NS = 300_000_000


def _duration_xml(tag: str, ns: int) -> str:
    sec, nanosec = divmod(ns, 1_000_000_000)
    return f"<{tag}><sec>{sec}</sec><nanosec>{nanosec}</nanosec></{tag}>"


def fastdds_profile_xml(heartbeat_period_ns: int = HEARTBEAT_PERIOD_NS,
                        announcement_period_ns: int = ANNOUNCEMENT_PERIOD_NS) -> str:
    """A Fast DDS XML profile whose writers ask for acknowledgements every
    ``heartbeat_period_ns`` and whose participants announce themselves every
    ``announcement_period_ns`` (Fast DDS's defaults: 3 s both)."""
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- Written by adaptive-joint-run for its processes (docs/ros_interface.md). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="adaptive_joint_run_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            {_duration_xml("leaseAnnouncement", announcement_period_ns)}
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <data_writer profile_name="adaptive_joint_run_writer" is_default_profile="true">
      <times>
        {_duration_xml("heartbeatPeriod", heartbeat_period_ns)}
      </times>
    </data_writer>
  </profiles>
</dds>
"""


def child_environment(out_dir: Path) -> dict[str, str]:
    """The children's environment: this process's, plus ``FASTRTPS_DEFAULT_PROFILES_FILE``
    pointing at ``out_dir/fastdds.xml`` (``fastdds_profile_xml``) unless the user set one,
    has a ``DEFAULT_FASTRTPS_PROFILES.xml`` in the working directory, or chose another RMW.

    Why: the plant waits at the end of a run until its readers acknowledged every
    ``/joint_states`` (so a recorder holds the whole run), and a reader acknowledges
    when the writer asks. At Fast DDS's default of every 3 s that wait took ~2.6 s of
    each run; at 0.1 s it takes ~0.1 s.
    """
    env = os.environ.copy()
    rmw = env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # Without the variable, Fast DDS reads this file of the working directory instead.
    own_file = Path(USER_PROFILES_FILE).is_file()
    if PROFILES_VARIABLE in env or own_file or not rmw.startswith("rmw_fastrtps"):
        return env
    profile = out_dir / "fastdds.xml"
    profile.write_text(fastdds_profile_xml(), encoding="utf-8")
    env[PROFILES_VARIABLE] = str(profile)
    return env


@contextlib.contextmanager
def profile_for_first_participant(env: dict[str, str]) -> Iterator[None]:
    """Within: this process's ``FASTRTPS_DEFAULT_PROFILES_FILE`` is ``env``'s.

    Fast DDS reads that file once per process, when it creates the first participant:
    so the bring-up's collector uses the children's profile when the bring-up is the
    process's first (``adaptive-joint-run``), and nothing changes in a process that had
    one before (a test). Its participant announcing itself every 0.3 s as well brought
    the nodes into its graph in ~1 s instead of ~3.6 s.
    """
    before = os.environ.get(PROFILES_VARIABLE)
    if PROFILES_VARIABLE in env:
        os.environ[PROFILES_VARIABLE] = env[PROFILES_VARIABLE]
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(PROFILES_VARIABLE, None)
        else:
            os.environ[PROFILES_VARIABLE] = before
