"""Command validation and the newest-wins mux of the simulator node (no ROS needed)."""
import math
import threading

import numpy as np
import pytest

from terrasim_ros.node_commands import (STEERING, TWIST, WHEELS, Command, CommandError,
                                        CommandMux, check_array_command, check_twist)

NAMES = ('w1_joint', 'w2_joint', 'w3_joint')
LO = np.array([-6.0, -6.0, -6.0])
HI = np.array([6.0, 6.0, 6.0])


@pytest.mark.colcon
def test_array_within_limits_passes_unchanged():
    values, clamped = check_array_command([1.0, -2.5, 0.0], names=NAMES, lower=LO, upper=HI)
    assert values.tolist() == [1.0, -2.5, 0.0]
    assert clamped == 0


def test_array_beyond_limits_is_clamped_per_element():
    values, clamped = check_array_command([10.0, -7.0, 6.0], names=NAMES, lower=LO, upper=HI)
    assert values.tolist() == [6.0, -6.0, 6.0]
    assert clamped == 2


@pytest.mark.parametrize('data', [[], [1.0, 2.0], [1.0, 2.0, 3.0, 4.0]])
def test_array_wrong_length_is_rejected(data):
    with pytest.raises(CommandError, match=f'expected 3 values.*got {len(data)}'):
        check_array_command(data, names=NAMES, lower=LO, upper=HI, source='wheels')


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_array_non_finite_entry_is_rejected_naming_the_joint(bad):
    with pytest.raises(CommandError, match=r'element 1 \(w2_joint\)'):
        check_array_command([0.0, bad, 0.0], names=NAMES, lower=LO, upper=HI)


def test_array_order_maps_message_order_to_model_order():
    # message order (w3, w1, w2) -> model order (w1, w2, w3)
    values, _ = check_array_command([3.0, 1.0, 2.0], names=('w3', 'w1', 'w2'), lower=LO,
                                    upper=HI, order=np.array([2, 0, 1]))
    assert values.tolist() == [1.0, 2.0, 3.0]


def test_empty_array_for_a_rover_without_steering():
    values, clamped = check_array_command([], names=(), lower=np.zeros(0), upper=np.zeros(0))
    assert values.shape == (0,) and clamped == 0
    with pytest.raises(CommandError):
        check_array_command([0.1], names=(), lower=np.zeros(0), upper=np.zeros(0))


def test_twist_checks():
    assert check_twist(0.3, -0.2) == (0.3, -0.2)
    with pytest.raises(CommandError, match='linear.x'):
        check_twist(math.nan, 0.0)
    with pytest.raises(CommandError, match='angular.z'):
        check_twist(0.0, math.inf)


@pytest.mark.colcon
def test_mux_newest_command_wins_and_is_applied_once():
    mux = CommandMux(timeout=0.5)
    mux.submit(Command(TWIST, (0.2, 0.0), 1.0, 'cmd_vel'))
    mux.submit(Command(WHEELS, (1.0, 1.0), 1.01, 'wheels'))
    command, timed_out = mux.poll(1.02)
    assert command.kind == WHEELS and not timed_out
    assert mux.poll(1.03) == (None, False)
    assert mux.accepted == 2


def test_mux_times_out_once_measured_from_the_newest_command():
    mux = CommandMux(timeout=0.5)
    assert mux.poll(0.0) == (None, False)          # no command ever: nothing to stop
    mux.submit(Command(TWIST, (0.1, 0.0), 2.0, 'cmd_vel'))
    mux.poll(2.0)
    assert mux.poll(2.49) == (None, False)
    assert mux.poll(2.5) == (None, True)           # exactly cmd_timeout after it
    assert mux.poll(3.0) == (None, False)          # reported once
    assert mux.age(3.0) == pytest.approx(1.0)
    mux.submit(Command(TWIST, (0.0, 0.0), 3.0, 'cmd_vel'))
    assert mux.poll(3.6)[1] is True                # a new command re-arms the timeout


@pytest.mark.parametrize('kind', [WHEELS, STEERING])
def test_mux_arrays_hold_like_forward_command_controller(kind):
    # forward_command_controller has no timeout: the last array holds.
    mux = CommandMux(timeout=0.5)
    mux.submit(Command(kind, (0.1,), 2.0, 'array'))
    assert mux.poll(2.0)[0].kind == kind
    assert mux.poll(2.6) == (None, False)
    assert mux.poll(1e6) == (None, False)
    # A twist after the array times out as before; an array after a twist holds.
    mux.submit(Command(TWIST, (0.2, 0.0), 10.0, 'cmd_vel'))
    mux.poll(10.0)
    assert mux.poll(10.5) == (None, True)
    mux.submit(Command(TWIST, (0.2, 0.0), 11.0, 'cmd_vel'))
    mux.submit(Command(kind, (0.1,), 11.1, 'array'))
    mux.poll(11.1)
    assert mux.poll(12.0) == (None, False)


def test_mux_timeout_zero_disables_it():
    mux = CommandMux(timeout=0.0)
    mux.submit(Command(TWIST, (0.2, 0.0), 0.0, 'cmd_vel'))
    mux.poll(0.0)
    assert mux.poll(1e6) == (None, False)


def test_mux_clear_and_reject_counters():
    mux = CommandMux()
    mux.submit(Command(WHEELS, (7.0,), 0.0, 'w', clamped=1))
    mux.reject('bad length')
    mux.clear()
    assert mux.poll(10.0) == (None, False)
    assert (mux.accepted, mux.rejected, mux.clamped) == (1, 1, 1)
    assert mux.last_error == 'bad length' and math.isinf(mux.age(0.0))


def test_mux_is_safe_under_concurrent_submitters():
    mux = CommandMux(timeout=0.5)
    n = 2000

    def submit(kind):
        for i in range(n):
            mux.submit(Command(kind, (float(i),), i * 1e-3, kind))
    threads = [threading.Thread(target=submit, args=(k,)) for k in (TWIST, WHEELS)]
    for t in threads:
        t.start()
    polled = 0
    while any(t.is_alive() for t in threads):
        polled += mux.poll(0.0)[0] is not None
    for t in threads:
        t.join()
    assert mux.accepted == 2 * n
    assert mux.last.values[0] == n - 1


def test_qos_mismatch_warns_once_per_best_effort_publisher():
    from terrasim_ros.node_commands import qos_mismatch_warnings
    seen = set()
    pubs = [('/', 'teleop', True), ('/', 'planner', False), ('/ns', 'joy', True)]
    out = qos_mismatch_warnings('/cmd_vel', True, pubs, seen)
    assert len(out) == 2 and 'teleop' in out[0] and '/ns/joy' in out[1]
    assert 'BEST_EFFORT' in out[0] and 'RELIABLE' in out[0]
    assert qos_mismatch_warnings('/cmd_vel', True, pubs, seen) == []          # once
    assert len(qos_mismatch_warnings('/wheel_velocity_controller/commands', True, pubs,
                                     seen)) == 2                             # per topic
    assert qos_mismatch_warnings('/x', False, pubs, set()) == []     # best effort hears all
