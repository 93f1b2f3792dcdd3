"""Test-run isolation for the ROS 2 tests: every test process (each run, each
xdist worker) gets a DDS domain of its own and discovery stays on this host,
so parallel runs never see each other."""

import fcntl
import os
import socket
import tempfile

#: Test processes take their domain from here; ``uuvctl demo`` picks its own
#: from 1..101 (uuvctl.ros.runtime.free_domain), so the two never meet.
TEST_DOMAINS = range(102, 201)
_domain_lock = None  # held open for the life of this process: the domain is ours


def _own_domain() -> int:
    """A ROS domain for this test process alone: unique among concurrent
    runs and xdist workers on this machine (an exclusive lock per domain, in
    the temporary directory), and unused by any other DDS program (its first
    participant's port, 7400 + 250 d + 10, is free)."""
    global _domain_lock
    start = (os.getpid() * 7919) % len(TEST_DOMAINS)  # spread the first tries
    for i in range(len(TEST_DOMAINS)):
        d = TEST_DOMAINS[(start + i) % len(TEST_DOMAINS)]
        fh = open(os.path.join(tempfile.gettempdir(), f"uuvctl-test-domain-{d}.lock"), "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            try:
                sock.bind(("0.0.0.0", 7400 + 250 * d + 10))
            except OSError:
                fh.close()
                continue
        _domain_lock = fh
        return d
    raise RuntimeError(f"no free ROS domain in {TEST_DOMAINS.start}..{TEST_DOMAINS.stop - 1} for this test run")


if "UUVCTL_TEST_DOMAIN_ID" in os.environ:
    os.environ["ROS_DOMAIN_ID"] = os.environ["UUVCTL_TEST_DOMAIN_ID"]
else:
    os.environ["ROS_DOMAIN_ID"] = str(_own_domain())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")


import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

# Property tests check behaviour, not speed (speed is bench/'s): no per-example
# deadline, which a loaded 2-core machine would break at random.
settings.register_profile("uuvctl", deadline=None)
settings.load_profile("uuvctl")


SITL_LONG_ENV = "UUVCTL_SITL_LONG"
#: The slowest modules (2-3 minutes each in a CI run) start first, so that no
#: worker begins one as the others end; the SITL ones (real time, starved by
#: a busy CPU) not beside the demo's and the workspace's first minutes.
SLOW_FIRST = ("test_demo", "test_workspace", "test_docs", "test_ardusub_guard", "test_ardusub_sitl", "test_bench",
              "test_ros_controller", "test_newcomer_ros", "test_ros_guidance", "test_ardusub_failsafes")


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``./run test`` uses ``--dist loadgroup``), a
    module's tests run on one worker, so its module fixtures (a SITL, a
    workspace, a demo run) are made once; a module may name a wider group.

    ``sitl_long`` flights (a minute and more of ArduSub SITL at real time)
    run only with UUVCTL_SITL_LONG=1: beside the suite's other system tests
    on two cores they starve SITL of CPU, and then it, and the SITL tests
    after them, fail at random."""
    long_skip = pytest.mark.skip(reason=f"a long flight on ArduSub SITL at real time: run it with {SITL_LONG_ENV}=1 "
                                        "on an otherwise idle machine")
    # pytest-xdist hands the groups out in the order collected; sorted is stable.
    items.sort(key=lambda item: SLOW_FIRST.index(item.module.__name__) if item.module.__name__ in SLOW_FIRST
               else len(SLOW_FIRST))
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
        if item.get_closest_marker("sitl_long") is not None and os.environ.get(SITL_LONG_ENV) != "1":
            item.add_marker(long_skip)


@pytest.fixture(scope="session")
def ros_node():
    """One rclpy context and test node for the whole run."""
    import rclpy

    rclpy.init()
    node = rclpy.create_node("uuvctl_test_harness")
    # In the global executor for good: rclpy.spin_once would add and remove
    # it on every call, at more than a callback's cost.
    rclpy.get_global_executor().add_node(node)
    yield node
    node.destroy_node()
    rclpy.shutdown()


#: What a test may leave on the shared test node, and how it goes. Every
#: spin walks all of a node's entities in Python: 300 forgotten
#: subscriptions made a 10 ms spin loop cost a third of a core.
_ENTITIES = (("subscriptions", "destroy_subscription"), ("publishers", "destroy_publisher"),
             ("clients", "destroy_client"), ("services", "destroy_service"), ("timers", "destroy_timer"))


def _destroy_what_was_added(node):
    """Snapshot ``node``'s entities; on resumption, destroy what was added since."""
    before = {kind: {id(e) for e in getattr(node, kind)} for kind, _ in _ENTITIES}
    yield
    for kind, destroy in _ENTITIES:
        for entity in [e for e in getattr(node, kind) if id(e) not in before[kind]]:
            getattr(node, destroy)(entity)


@pytest.fixture(autouse=True)
def _ros_node_entities_of_the_test(request):
    """A test's subscriptions, publishers, clients, services and timers on
    the shared node are destroyed after it (the module's fixtures' are
    made before this snapshot and stay)."""
    if "ros_node" not in request.fixturenames:
        yield
        return
    yield from _destroy_what_was_added(request.getfixturevalue("ros_node"))


@pytest.fixture(scope="module", autouse=True)
def _ros_node_entities_of_the_module(request):
    """The module fixtures' entities on the shared node, destroyed after the module."""
    if not any("ros_node" in item.fixturenames for item in request.session.items if item.module is request.module):
        yield
        return
    yield from _destroy_what_was_added(request.getfixturevalue("ros_node"))


@pytest.fixture
def controller(ros_node, tmp_path):
    """Factory: start a controller node process in a fresh namespace and
    return (process, harness). Stopped at the end of the test."""
    from ros_harness import Harness, NodeProcess, unique_ns

    started, harnesses = [], []

    def start(params=None, extra=(), ns=None, odometry_topic=None, wait=True, armed=True):
        """``armed``: start the node armed (``arming.required: false``), for
        the tests that are not about arming; ``test_ros_safety`` arms through
        the service."""
        ns = ns or unique_ns()
        if armed:
            params = {"arming.required": False, **(params or {})}
        proc = NodeProcess("controller", tmp_path, ns, params, extra)
        started.append(proc)
        h = Harness(ros_node, ns, odometry_topic)
        harnesses.append(h)
        if wait:
            h.wait_ready(proc)
        return proc, h

    yield start
    for proc in started:
        proc.stop()
    for h in harnesses:
        h.close()


# `./run mutate` (tools/mutate.py) runs the tests once per mutant at low
# priority: the same 25 examples every time, no deadline to trip under load,
# and no shrinking of a failure (a killed mutant needs no minimal example).
from hypothesis import Phase as _Phase  # noqa: E402
from hypothesis import settings as _hypothesis_settings  # noqa: E402

_hypothesis_settings.register_profile("mutate", deadline=None, derandomize=True, max_examples=25,
                                      phases=[_Phase.explicit, _Phase.generate])
if os.environ.get("HYPOTHESIS_PROFILE"):
    _hypothesis_settings.load_profile(os.environ["HYPOTHESIS_PROFILE"])
