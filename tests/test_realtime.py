"""Real-time scheduling of the diagram's thread (``Ur5RtdeDriver.realtime_priority``): the
config check at load, priority 0 leaves the policy alone, a refusal warns and continues, and
the perception workers (a thread, a spawned child) run SCHED_OTHER beside a SCHED_FIFO loop."""

from __future__ import annotations

import logging
import os
import threading

import pytest

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.driver_configs import Ur5RtdeDriver
from miscgrasp_drake.realtime import is_realtime, policy_name, realtime_scheduling
from miscgrasp_drake.scenario import ScenarioError, load_scenario
from miscgrasp_drake.systems.async_worker import AsyncWorker

HARDWARE = DIAGRAMS_DIR / "hardware_ur5_robotiq.yaml"
OPTION = "model_drivers.ur5.realtime_priority"


@pytest.mark.parametrize(("value", "needle"), [(120, "≤ 99"), (-1, "≥ 0")])
def test_an_out_of_range_priority_is_a_one_line_error_at_load(value, needle):
    with pytest.raises(ScenarioError) as e:
        load_scenario(HARDWARE, scenario_text=f"model_drivers: {{ur5: !Ur5RtdeDriver "
                                              f"{{realtime_priority: {value}}}}}")
    message = str(e.value)
    assert OPTION in message and needle in message and "SCHED_FIFO" in message, message
    assert "\n" not in message
    with pytest.raises(ValueError, match="realtime_priority"):
        Ur5RtdeDriver(realtime_priority=value).validate()


def test_the_shipped_hardware_scenario_asks_for_a_valid_priority():
    priority = load_scenario(HARDWARE).model_drivers["ur5"].realtime_priority
    assert 0 <= priority <= 99


def test_priority_zero_leaves_the_scheduling_alone(monkeypatch):
    before = os.sched_getscheduler(0), os.sched_getparam(0)
    calls = []
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: calls.append(a))
    with realtime_scheduling(0, option=OPTION) as applied:
        assert not applied
        assert (os.sched_getscheduler(0), os.sched_getparam(0)) == before
    assert calls == []


def test_a_refused_priority_warns_once_naming_the_option_and_continues(monkeypatch, caplog):
    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with caplog.at_level(logging.WARNING, logger="miscgrasp_drake.realtime"):
        with realtime_scheduling(80, option=OPTION) as applied:
            assert not applied
    warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warnings) == 1, warnings
    assert OPTION in warnings[0] and "CAP_SYS_NICE" in warnings[0] and "rtprio" in warnings[0]


def test_the_workers_of_a_fifo_loop_run_sched_other():
    before = policy_name()
    with realtime_scheduling(1, option=OPTION) as applied:
        if not applied:
            pytest.skip("this process may not use SCHED_FIFO (no CAP_SYS_NICE / rtprio)")
        assert policy_name() == "SCHED_FIFO 1" and is_realtime()
        seen = []
        plain = threading.Thread(target=lambda: seen.append(policy_name()))
        plain.start()
        plain.join()
        thread, process = AsyncWorker("rt-test"), AsyncWorker("rt-test", process=True)
        try:
            in_thread = thread.result(thread.submit(policy_name), timeout=10)
            # A job in the spawned child: its main thread, after the worker's initializer.
            in_child = process.result(process.submit(os.sched_getscheduler, 0), timeout=30)
        finally:
            thread.close()
            process.close()
    assert seen == ["SCHED_OTHER"]  # SCHED_RESET_ON_FORK: threads started from it too
    assert in_thread == "SCHED_OTHER"
    assert in_child == os.SCHED_OTHER  # no reset-on-fork flag left either
    assert policy_name() == before  # restored after the block
