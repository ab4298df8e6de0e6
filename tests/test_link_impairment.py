"""The link's impairments (`cosim.link_impairment`) on integer time, driven directly: latency
and jitter delay the state and the commands by what they say, losses come at their
probability (within 5 standard errors), a lost command is held until the failsafe timeout and
then zero thrust, and nothing at all changes with every impairment off."""

from __future__ import annotations

import math

import numpy as np

from sqs_cosim.cosim.link_impairment import LinkImpairment, validate_link

PERIOD_US = 10_000


def _link(**table) -> LinkImpairment:
    return LinkImpairment(validate_link(table, "test"), PERIOD_US, experiment_seed=0)


def _state(k: int) -> tuple[np.ndarray, np.ndarray]:
    return np.full(6, float(k)), np.full(6, -float(k))


def test_with_every_impairment_off_the_link_changes_nothing():
    link = _link()
    for k in range(100):
        eta, nu = _state(k)
        handed = link.state(k * PERIOD_US, eta, nu)
        assert np.array_equal(handed[0], eta) and np.array_equal(handed[1], nu)
        commands = np.full(8, k * 0.01)
        assert np.array_equal(link.commands(k * PERIOD_US, commands, 8), commands)
    assert link.failsafe_periods == 0 and link.summary()["link_impairment_counts"]["states_lost"] == 0


def test_latency_delays_the_state_and_the_commands_by_whole_periods_of_it():
    link = _link(state_latency_ms=30.0, command_latency_ms=20.0)
    handed, applied = [], []
    for k in range(50):
        eta, nu = link.state(k * PERIOD_US, *_state(k))
        handed.append(eta[0])
        applied.append(link.commands(k * PERIOD_US, np.full(8, float(k)), 8)[0])
    # the first state (t = 0) arrives at once, then each 3 periods late
    assert handed[:4] == [0.0, 0.0, 0.0, 0.0] and handed[10:] == [float(k - 3) for k in range(10, 50)]
    # commands 2 periods late; zero (no failsafe: none has arrived yet) before the first
    assert applied[:2] == [0.0, 0.0] and applied[2:] == [float(k - 2) for k in range(2, 50)]
    assert link.failsafe_periods == 0 and link.max_state_age_us == 30_000


def test_jitter_delays_each_message_within_its_bound_and_the_newest_sent_wins():
    link = _link(state_latency_ms=20.0, jitter_ms=25.0)
    sent_of_handed = []
    for k in range(5000):
        eta, _ = link.state(k * PERIOD_US, *_state(k))
        sent_of_handed.append(int(eta[0]))
    ages = np.arange(5000)[5:] - np.array(sent_of_handed[5:])
    # 20 ms + [0, 25) ms, counted at the first period at or after the arrival: 2 to 5 periods
    assert ages.min() >= 2 and ages.max() <= 5 and {3, 4} <= set(ages)
    assert np.all(np.diff(sent_of_handed) >= 0)  # never an older state after a newer one


def test_losses_come_at_their_probability_and_a_lost_command_is_held():
    p, n = 0.2, 20_000
    link = _link(loss_probability=p, seed=5)
    held = 0
    previous = None
    for k in range(n):
        link.state(k * PERIOD_US, *_state(k))
        applied = link.commands(k * PERIOD_US, np.full(8, float(k)), 8)
        if applied[0] != k:
            held += 1
            assert applied[0] == previous or applied[0] == 0.0
        previous = applied[0]
    counts = link.summary()["link_impairment_counts"]
    for sent, lost in ((counts["states_sent"] - 1, counts["states_lost"]), (counts["commands_sent"],
                                                                            counts["commands_lost"])):
        assert abs(lost / sent - p) < 5 * math.sqrt(p * (1 - p) / sent)
    assert held == counts["commands_lost"]  # each lost command: the last one held a period


def test_the_failsafe_zeroes_thrust_once_the_newest_command_is_older_than_its_timeout():
    link = _link(failsafe_timeout_ms=25.0)
    assert link.commands(0, np.ones(8), 8).tolist() == [1.0] * 8
    assert link.commands(10_000, None, 8).tolist() == [1.0] * 8  # the controller not heard: held
    assert link.commands(20_000, None, 8).tolist() == [1.0] * 8
    assert link.commands(30_000, None, 8).tolist() == [0.0] * 8  # 30 ms > 25 ms: zero thrust
    assert link.failsafe_periods == 1
    assert link.commands(40_000, np.full(8, 0.5), 8).tolist() == [0.5] * 8  # control resumes
    default = _link(command_latency_ms=40.0, jitter_ms=5.0)
    assert default.failsafe_us == 40_000 + 5_000 + 3 * PERIOD_US  # latency + jitter + 3 periods


def test_one_seed_gives_the_same_losses():
    def losses(seed):
        link = _link(loss_probability=0.3, jitter_ms=15.0, seed=seed)
        return [link.state(k * PERIOD_US, *_state(k))[0][0] for k in range(500)]

    assert losses(1) == losses(1) and losses(1) != losses(2)
