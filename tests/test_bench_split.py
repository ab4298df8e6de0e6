"""`python -m bench split` times the lockstep run's own work carried several ways; these tests
hold that they all carry the same work (so the figures compare like with like)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # bench/ lives beside tests/, not in the package

from bench.split import OneProcess, OneProcessWithLink, SharedMemory, TwoProcesses, shared_memory_works  # noqa: E402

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


TWO_CPUS = len(os.sched_getaffinity(0)) > 1
needs_two_cpus = pytest.mark.skipif(not TWO_CPUS, reason="the spinning cases need two CPUs")


def _split_state(case) -> np.ndarray:
    try:
        case(STEPS // 2)
        case(STEPS - STEPS // 2)  # a second call picks up where the first stopped, as in the rounds
        return _state(case)
    finally:
        case.close()


def test_raw_udp_split_carries_the_work_bit_for_bit(one_process):
    case = TwoProcesses((None, None))
    split = _split_state(case)
    assert case.child.returncode == 0
    assert np.array_equal(split, one_process)  # float64 both ways: nothing lost on the wire
    assert np.linalg.norm(one_process[6:]) > 1e-3  # and the vehicle did move


@needs_two_cpus
def test_spinning_udp_split_carries_the_work_bit_for_bit(one_process):
    cpus = sorted(os.sched_getaffinity(0))
    case = TwoProcesses((cpus[-1], cpus[0]), spin=True)
    assert np.array_equal(_split_state(case), one_process)
    assert case.child.returncode == 0
    assert os.sched_getaffinity(0) == set(cpus)  # the plant's pinning ends with the case


@needs_two_cpus
@pytest.mark.skipif(not shared_memory_works(), reason="the shared-memory case is x86-64 only")
def test_shared_memory_split_carries_the_work_bit_for_bit(one_process):
    cpus = sorted(os.sched_getaffinity(0))
    case = SharedMemory((cpus[-1], cpus[0]))
    page_file = case._file.name
    assert np.array_equal(_split_state(case), one_process)
    assert case.child.returncode == 0
    assert not os.path.exists(page_file)  # the page's file goes with the case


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


def test_a_case_that_fails_to_start_closes_the_cases_started_before_it():
    """So a benchmark whose third case cannot start leaves none of the others' children behind."""
    from bench.timing import started_cases

    first = TwoProcesses((None, None))
    child = first.child

    def fails():
        raise OSError("no such CPU")

    with pytest.raises(OSError, match="no such CPU"):
        with started_cases([("first", lambda: first), ("second", fails)]):
            pytest.fail("the block must not run")
    assert child.wait(timeout=10) is not None  # the first case's controller process has ended


def test_the_hil_floor_sends_a_signed_steps_datagram_sizes():
    """`bench hil`'s floor: the round trip of the datagrams a signed lockstep step sends (one
    frame out, two back, each 13 signature bytes longer than unsigned)."""
    from bench.link import lockstep_datagram_sizes

    (state, answer), (signed_state, signed_answer) = lockstep_datagram_sizes(), lockstep_datagram_sizes(True)
    assert (signed_state, signed_answer) == (state + 13, answer + 26)
