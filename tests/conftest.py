"""Test-wide set-up: keep DDS on this machine and give every test run its own domain.

The network rule of the cell: nothing a test starts talks beyond localhost, and two
concurrent runs (a developer's and CI's) must not see each other's nodes.
"""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(20 + os.getpid() % 80))
os.environ.setdefault("REARRANGE_CONFIG_DIR", str(ROOT / "config"))
# Large images over shared memory, UDP on loopback only (see config/fastdds.xml).
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(ROOT / "config" / "fastdds.xml"))

if "AMENT_PREFIX_PATH" not in os.environ:
    sys.exit("tests need the workspace environment: run `make test` or `source env.sh` first")
