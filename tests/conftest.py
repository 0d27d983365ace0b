"""Fixtures for the in-process integration tests: a private rclpy Context per test, and a ROS
domain per pytest-xdist worker."""
from __future__ import annotations

import os

import pytest


def pytest_configure(config) -> None:
    """Under pytest-xdist (scripts/test runs one worker per core) each worker process holds a
    ROS domain of its own for its whole life (ftc_common.domains: no participant on it, its
    lock file held), so two workers' graphs never see each other; tests that choose their own
    domain (the harness, scripts/ftc run) still do. Set before any rclpy.init of the worker,
    as is discovery on this machine without shared memory (ftc_common.discovery)."""
    from ftc_common import discovery

    discovery.force_local()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        from ftc_common.domains import hold_free_domain

        lock = hold_free_domain()
        config.stash[_DOMAIN_LOCK] = lock
        os.environ["ROS_DOMAIN_ID"] = str(lock.domain)


_DOMAIN_LOCK = pytest.StashKey()


@pytest.fixture
def ros_context():
    """An initialised rclpy Context of the test's own, shut down afterwards.

    A private context (as in rclpy's own test_executor.py) keeps tests from sharing nodes
    or the global default context.
    """
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


@pytest.fixture(scope="session")
def recorded_run(tmp_path_factory):
    """``recorded_run(scenario, configuration)`` -> (run dir, metrics), each run once per session
    (in process), so tests of one run's bag share it."""
    cache: dict[tuple[str, str], tuple] = {}

    def run(scenario_name: str, configuration_name: str):
        key = (scenario_name, configuration_name)
        if key not in cache:
            from vehicle_sim.scenario import load_scenario

            from ftc_tools.configurations import configuration
            from ftc_tools.launcher import run_in_process, write_params
            from ftc_tools.run_metrics import metrics_from_bag

            scenario = load_scenario(scenario_name)
            config = configuration(configuration_name)
            out = tmp_path_factory.mktemp(f"{scenario_name}-{configuration_name}")
            params = write_params(out, scenario, config, out / "bag")
            result = run_in_process(config, params, scenario.duration_s, f"{scenario_name} {configuration_name}")
            assert result.status == "complete", result.message
            cache[key] = (out, metrics_from_bag(out / "bag", scenario, configuration_name, result.wall_time_s),
                          result)
        return cache[key]

    return run


@pytest.fixture(scope="session")
def scored_run():
    """``scored_run(scenario, configuration)`` -> metrics.json content of the run, by the
    headless runner (each once per session). For acceptance figures, which are the algorithms'
    and the plant's: the headless run equals the node graph's to 1e-9
    (src/ftc_tools/test/test_headless.py, tests/test_golden.py) at a tenth of its cost; tests
    that need the graph's bag use ``recorded_run``."""
    cache: dict[tuple[str, str], dict] = {}

    def run(scenario_name: str, configuration_name: str) -> dict:
        key = (scenario_name, configuration_name)
        if key not in cache:
            from ftc_tools.headless import run_headless
            cache[key] = run_headless(scenario_name, configuration_name).metrics
        return cache[key]

    return run
