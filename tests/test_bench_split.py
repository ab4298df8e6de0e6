"""`python -m bench split` times the lockstep run's own work carried three ways; these tests
hold that the three carry the same work (so the figures compare like with like)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # bench/ lives beside tests/, not in the package

from bench.split import OneProcess, OneProcessWithLink, TwoProcesses  # noqa: E402

pytestmark = pytest.mark.processes

STEPS = 60


def _state(case) -> np.ndarray:
    return np.concatenate([case.plant.eta, case.plant.nu])


@pytest.fixture(scope="module")
def one_process():
    case = OneProcess()
    case(STEPS)
    yield _state(case)
    case.close()


def test_raw_udp_split_carries_the_work_bit_for_bit(one_process):
    case = TwoProcesses(None)
    try:
        case(STEPS)
        split = _state(case)
    finally:
        case.close()
    assert case.child.returncode == 0
    assert np.array_equal(split, one_process)  # float64 both ways: nothing lost on the wire
    assert np.linalg.norm(one_process[6:]) > 1e-3  # and the vehicle did move


def test_link_case_carries_the_work_through_mavlink(one_process):
    case = OneProcessWithLink()
    try:
        case(STEPS)
        linked = _state(case)
        report = case.vehicle.report()
    finally:
        case.close()
    assert report["setpoints"] == STEPS and report["dropped"] == 0 and report["diagnostics"] == STEPS
    # ODOMETRY carries float32 and the commands come back as float32: close, not equal
    assert np.allclose(linked, one_process, rtol=0, atol=1e-4)
    assert not np.array_equal(linked, one_process)


def test_running_past_the_design_says_how_to_fix_it():
    case = OneProcess()
    try:
        with pytest.raises(ValueError, match=r"run past the experiment's 15000; use fewer --rounds or --steps"):
            case(15_001)
    finally:
        case.close()
