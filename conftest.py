"""Workspace-wide pytest fixtures: DDS isolation, temporary paths, the project root."""
import itertools
import os
from pathlib import Path
import signal
from typing import Iterator

import pytest

ROOT = Path(__file__).resolve().parent
DDS_PROFILE = ROOT / 'validation_pkg' / 'config' / 'fastdds_profile.xml'
_domain_counter = itertools.count()

# A suite started in the background of a non-interactive shell (`run_tests &`, nohup) inherits
# SIGINT ignored, and so would every node it starts: Python then never installs its handler
# there, and the tests that interrupt a node see it ignore the Ctrl-C. A handler (unlike
# SIG_IGN) is reset to the default by exec, so the children start as from a terminal.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def _next_domain_id() -> int:
    # Spread over 1..100 by process id so that parallel pytest runs do not share a domain.
    return 1 + (os.getpid() * 7 + next(_domain_counter)) % 100


@pytest.fixture(autouse=True)
def ros_isolation(monkeypatch: pytest.MonkeyPatch) -> int:
    """Give every test its own ROS_DOMAIN_ID, with discovery kept on localhost."""
    domain_id = _next_domain_id()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('MUJOCO_GL', os.environ.get('MUJOCO_GL', 'egl'))
    # The project's Fast DDS profile (shared memory large enough for camera images), as
    # run_pipeline gives every node; processes the tests start inherit it.
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(DDS_PROFILE))
    return domain_id


@pytest.fixture
def project_root() -> Path:
    """Return the checkout's root folder."""
    return ROOT


_module_domain_counter = itertools.count()


@pytest.fixture(scope='module')
def module_ros_domain() -> Iterator[int]:
    """
    Give a module-scoped graph a ROS domain of its own (101..200, away from the per-test ones).

    Module-scoped fixtures are set up before the per-test `ros_isolation`: without this a node
    they start would run on the ambient domain, shared with whatever else runs there.
    """
    patch = pytest.MonkeyPatch()
    domain_id = 101 + (os.getpid() * 7 + next(_module_domain_counter)) % 100
    patch.setenv('ROS_DOMAIN_ID', str(domain_id))
    patch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    patch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(DDS_PROFILE))
    try:
        yield domain_id
    finally:
        patch.undo()
