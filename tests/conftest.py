"""Test-wide set-up: keep DDS on this machine and give every test module its own domain.

The network rule of the cell: nothing a test starts talks beyond localhost, and two
concurrent runs (a developer's and CI's) must not see each other's nodes. Neither may two
modules of one run: a node a module leaves behind stays on the graph after the module (an
rclpy node whose action server was not destroyed lives until the garbage collector frees it,
and a SIGKILLed process's participant until its 20 s DDS lease runs out), and a later module
that checks "no actor on the graph" would find it. So every module runs in a ROS_DOMAIN_ID of
its own, leased with an flock under the temp folder: no concurrent pytest run holds it, and the
previous module's domain is not reused next.
"""

import fcntl
import itertools
import os
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOMAINS = range(20, 100)  # 0-101 are safe on Linux; the tools' own defaults use 30-89 as well
_LOCKS = Path(tempfile.gettempdir()) / "rearrange-ros-domains"
_next = itertools.count(os.getpid())


def lease_domain() -> tuple[int, object]:
    """A domain id no other process of these tests holds, and its lock (close it to release)."""
    _LOCKS.mkdir(exist_ok=True)
    for _ in DOMAINS:
        domain = DOMAINS[next(_next) % len(DOMAINS)]
        lock = open(_LOCKS / f"{domain}.lock", "w")  # noqa: SIM115 - held while in use
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        return domain, lock
    raise RuntimeError(f"every ROS domain in {DOMAINS} is in use by other test runs")


os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# The run's own domain, for anything outside a module (collection); modules get their own.
_SESSION_DOMAIN, _session_lock = lease_domain()
os.environ["ROS_DOMAIN_ID"] = str(_SESSION_DOMAIN)
os.environ.setdefault("REARRANGE_CONFIG_DIR", str(ROOT / "config"))
# Large images over shared memory, UDP on loopback only (see config/fastdds.xml).
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(ROOT / "config" / "fastdds.xml"))

if "AMENT_PREFIX_PATH" not in os.environ:
    sys.exit("tests need the workspace environment: run `make test` or `source env.sh` first")


@pytest.fixture(scope="module", autouse=True)
def ros_domain():
    """This module's own ROS_DOMAIN_ID (set before its fixtures start nodes or processes)."""
    domain, lock = lease_domain()
    previous = os.environ["ROS_DOMAIN_ID"]
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    try:
        yield domain
    finally:
        os.environ["ROS_DOMAIN_ID"] = previous
        lock.close()
