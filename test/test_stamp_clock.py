"""The stamp-to-local offset estimate on synthetic stamps and receive times (no rclpy)."""
import math

import numpy as np
import pytest

from anat_control.control.stamp_clock import StampClock

pytestmark = pytest.mark.unit

S = 1_000_000_000
MS = 1_000_000
WALL_STAMP0 = 1_765_000_000 * S + 123_456_789   # a driver stamping with its wall clock
LOCAL0 = 52_000.25                               # the receiver's monotonic clock (s)


def stream(n, period_s=0.01, delay_s=None, stamp0=WALL_STAMP0, local0=LOCAL0, rate=1.0):
    """n states: stamps every period on the sender's clock, received after delay_s[k] on a
    local clock that runs ``rate`` times the sender's. Returns (stamps_ns, locals_s)."""
    delay_s = np.zeros(n) if delay_s is None else np.asarray(delay_s, dtype=float)
    k = np.arange(n)
    stamps = stamp0 + k * round(period_s * S)
    local = local0 + rate * k * period_s + delay_s
    return [int(s) for s in stamps], local.tolist()


def ages_of(clock, stamps, local):
    return np.array([clock.observe(s, t) for s, t in zip(stamps, local, strict=True)])


def test_jittered_delays_give_the_excess_over_the_fastest():
    rng = np.random.default_rng(3)
    delay = rng.uniform(0.001, 0.004, 2000)
    delay[[0, 7]] = 0.001                       # the floor, reached early
    clock = StampClock()
    ages = ages_of(clock, *stream(2000, delay_s=delay))
    assert ages[0] == 0.0 and clock.samples == 2000 and clock.steps == 0
    # age = the excess delay over the floor, minus at most what the floor rose meanwhile
    # (ρ = 1e-3 s/s: 10 µs per period, 20 ms over the run)
    excess = delay - 0.001
    assert np.all(ages <= excess + 1e-9)
    assert np.all(ages >= excess - 1e-3 * (0.01 * np.arange(2000) + 0.004) - 1e-9)
    assert np.mean(ages) == pytest.approx(np.mean(excess), abs=2e-4)
    # the offset: local − stamp of the fastest, here the clocks' offset plus 1 ms
    true_offset = (LOCAL0 * S - WALL_STAMP0) / S
    assert true_offset + 0.001 - 1e-6 <= clock.offset_s <= true_offset + 0.001 + 0.02 + 1e-6


def test_a_cut_burst_is_old_however_long_the_cut():
    for cut_s in (0.3, 1.0, 5.0, 60.0):
        n_before, n_cut = 100, round(cut_s / 0.01)
        delay = np.full(n_before + n_cut + 50, 0.002)
        # the states of the cut wait in a queue and come all at once when the link returns,
        # 0.1 ms apart
        back = np.arange(n_cut) * 0.01
        delay[n_before:n_before + n_cut] = cut_s - back + 0.0001 * np.arange(n_cut)
        clock = StampClock()
        ages = ages_of(clock, *stream(len(delay), delay_s=delay))
        burst = ages[n_before:n_before + n_cut]
        # the age is the wait, less what the floor rose (ρ · the cut and the burst's span)
        np.testing.assert_allclose(burst, delay[n_before:n_before + n_cut] - 0.002,
                                   atol=1e-3 * (cut_s + n_cut * 1e-4 + 0.02))
        assert burst[0] > cut_s - 0.002 - 1e-3 * (cut_s + 0.05)
        assert np.all(ages[:n_before] == 0.0) and np.all(ages[-50:] < 1e-9)
        assert clock.steps == 0


@pytest.mark.slow
def test_a_sliding_window_minimum_would_take_the_burst_for_fresh():
    """Why a leaky minimum: after a cut longer than a window, a window minimum has only the
    burst, a decreasing sequence of delays, and gives each queued state age 0."""
    cut_s, n_cut = 12.0, 1200
    delay = np.concatenate([np.full(100, 0.002),
                            cut_s - np.arange(n_cut) * 0.01 + 0.0001 * np.arange(n_cut)])
    stamps, local = stream(len(delay), delay_s=delay)
    d = np.array(local) - (np.array(stamps) - WALL_STAMP0) / S   # offset removed: delays
    window_s = 10.0
    window_ages = [d[k] - min(d[j] for j in range(k + 1) if local[j] >= local[k] - window_s)
                   for k in range(100, 100 + n_cut)]
    assert max(window_ages) < 0.001            # every stale state looks fresh
    ages = ages_of(StampClock(), stamps, local)[100:]
    assert np.all(ages > 0.1)                  # the leaky minimum keeps its floor


def test_sim_time_far_from_the_local_clock_is_absorbed_exactly():
    # stamps from 0 (sim time), local clock at 52 000 s; and a wall-clock stamp ahead of a
    # monotonic clock by 1.7e9 s: the integer arithmetic keeps nanoseconds
    for stamp0, local0 in ((0, LOCAL0), (WALL_STAMP0, 1.5)):
        delay = np.full(50, 0.0005)
        delay[30] = 0.0035
        clock = StampClock()
        ages = ages_of(clock, *stream(50, delay_s=delay, stamp0=stamp0, local0=local0))
        # 3 ms later than the others, less the floor's rise since the last state (ρ·13 ms)
        assert ages[30] == pytest.approx(0.003 - 1e-3 * 0.013, abs=1e-9)
        assert np.all(np.delete(ages, 30) == 0.0)


def test_a_clock_stepped_back_starts_again_and_a_reordering_does_not():
    clock = StampClock(step_s=0.1)
    stamps, local = stream(100)
    ages_of(clock, stamps, local)
    # a state overtaken in transit by the one after it: 10 ms older than the newest, 12 ms late
    assert clock.observe(stamps[-1] - 10 * MS, local[-1] + 0.002) == pytest.approx(0.012,
                                                                                  abs=1e-5)
    assert clock.steps == 0
    # the simulated driver restarts: stamps from 0 again, 3 s later
    restarted, local2 = stream(100, stamp0=0, local0=local[-1] + 3.0)
    ages = ages_of(clock, restarted, local2)
    assert clock.steps == 1 and np.all(ages == 0.0)
    # stepped forward (an NTP step on the driver's host): the floor follows at once
    ahead = [s + 2 * S for s in restarted]
    later = [t + 1.0 for t in local2]
    assert np.all(ages_of(clock, ahead, later) == 0.0) and clock.steps == 1


def test_clock_drift_below_the_rise_rate_is_followed():
    n = 10_000   # 100 s at 100 Hz
    for rate, bound in ((1 + 2e-4, 1e-9), (1 - 2e-4, 1e-9)):
        clock = StampClock(rise=1e-3)
        ages = ages_of(clock, *stream(n, rate=rate))
        # a local clock faster than the stamps: d grows 0.2 ms/s, the floor rises 1 ms/s
        assert ages.max() <= bound + 1e-9, rate
    # faster than the rise: the age grows by the difference, as documented
    clock = StampClock(rise=1e-3)
    ages = ages_of(clock, *stream(n, rate=1 + 3e-3))
    assert ages[-1] == pytest.approx(2e-3 * 100, rel=0.02)


def test_the_first_state_has_age_zero_and_a_faster_one_lowers_the_floor():
    clock = StampClock()
    assert clock.offset_s is None and clock.age(WALL_STAMP0, LOCAL0) is None
    delay = np.array([0.050, 0.001, 0.001, 0.030])
    ages = ages_of(clock, *stream(4, delay_s=delay))
    np.testing.assert_allclose(ages, [0.0, 0.0, 0.0, 0.029], atol=5e-5)


def test_age_does_not_change_the_estimate_and_local_time_going_back_is_no_time():
    clock = StampClock()
    stamps, local = stream(10, delay_s=np.full(10, 0.001))
    ages_of(clock, stamps, local)
    offset, samples = clock.offset_s, clock.samples
    assert clock.age(stamps[-1] - 500 * MS, local[-1]) == pytest.approx(0.5, abs=1e-6)
    assert (clock.offset_s, clock.samples) == (offset, samples)
    # a local time before the last one: no time passed, the floor does not rise
    assert clock.observe(stamps[-1] + 10 * MS, local[-1] - 1.0) == 0.0
    assert clock.offset_s < offset
    clock.reset()
    assert clock.offset_s is None and clock.samples == 0


def test_bad_settings_are_refused_by_name():
    with pytest.raises(ValueError, match='rise'):
        StampClock(rise=-1e-3)
    with pytest.raises(ValueError, match='rise'):
        StampClock(rise=math.nan)
    with pytest.raises(ValueError, match='step_s'):
        StampClock(step_s=0.0)
    clock = StampClock()
    with pytest.raises(ValueError, match='step_s'):
        clock.step_s = math.inf
    clock.step_s = 0.25
    assert clock.step_s == 0.25


def test_an_age_limit_refuses_the_commands_a_cut_delayed():
    from anat_control.control.stamp_clock import AgeLimit
    limit = AgeLimit(max_age_s=0.1)
    # commands every 10 ms on the controller's clock, received 0.5 ms later on the plant's
    stamps, local = stream(100, delay_s=np.full(100, 0.0005), stamp0=7 * S, local0=LOCAL0)
    assert all(limit.accept(s, t) for s, t in zip(stamps, local, strict=True))
    # the link goes down for 1 s: the one command written meanwhile (the timeout's zero)
    # waits in a kernel queue and arrives with the fresh ones
    zero_stamp = stamps[-1] + 500 * MS
    back = local[-1] + 1.0
    assert not limit.accept(zero_stamp, back)
    assert limit.last_age_s == pytest.approx(0.5, abs=2e-3)
    fresh = [stamps[-1] + round(1.0 * S) + k * 10 * MS for k in range(5)]
    assert all(limit.accept(s, back + 0.0005 + k * 0.01) for k, s in enumerate(fresh))
    assert (limit.accepted, limit.refused) == (105, 1)
    with pytest.raises(ValueError, match='max_age_s'):
        AgeLimit(0.0)


def test_a_held_start_repeats_its_stamp_and_the_states_after_it_are_not_old():
    """The plant repeats its first stamp until the first command acts (0.33 s here), then its
    time starts there: the states after the hold are at most one period (the wait for that
    first command) older than the last held one, not the hold's 0.33 s."""
    clock = StampClock()
    stamp0 = WALL_STAMP0
    for k in range(34):  # held: the same stamp every 10 ms
        assert clock.observe(stamp0, LOCAL0 + 0.01 * k + 1e-4) == 0.0
    resumed = LOCAL0 + 0.34
    ages = [clock.observe(stamp0 + (k + 1) * 10 * MS, resumed + 0.01 * (k + 1) + 1e-4)
            for k in range(100)]
    assert max(ages) <= 0.0101
    # a state that then waits in a queue is still old by its wait
    assert clock.observe(stamp0 + 101 * 10 * MS, resumed + 1.01 + 0.25) == \
        pytest.approx(0.25, abs=0.011)  # + up to the one period of the resume
