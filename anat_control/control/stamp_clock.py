"""How old a stamped message is, when the stamps come from another host's clock.

A driver stamps its joint states with its own clock; the controller receives them on another
host whose clock is offset by an unknown, slowly drifting amount (and, in simulation, the
stamps are sim time, nowhere near the wall clock). The age of a message cannot be read as
``local − stamp`` then, but its *excess* delay can: for every message

    d = local_receive_time − stamp = offset + transport delay,

and the least-delayed messages have d ≈ offset + the latency floor. :class:`StampClock`
keeps that floor, D, and gives each message's age as ``d − D``: 0 for a message that came as
fast as the fastest, the cut's length for a state that waited in a queue while the link was
down.

D is a leaky running minimum: ``D_k = min(d_k, D_{k−1} + ρ·(local_k − local_{k−1}))``. A
message faster than any before lowers D at once (a clock stepped forward, a shorter path);
D can rise (clocks drift apart, the path gets longer) only at the rate ρ (``rise``, s per s,
default 1e-3). Why not a minimum over a sliding window: a cut longer than the window empties
it, and the burst of queued states that follows is a sequence of decreasing d (each newer one
waited less), so every one of them would in turn be the window's new minimum, of age 0, and
be answered. The leaky minimum keeps its floor across any cut (it has risen by only ρ·cut,
5 ms after a 5 s cut) and still follows real drift: clocks disciplined by NTP differ in rate
by at most its 500 ppm slew limit, free-running crystals by about 100 ppm, both below ρ.

A clock stepped back (the stamps go back: a simulated driver restarted, an NTP step on the
driver's host) would make every later message look old by the step. So when a stamp is older
than the newest one seen *and* its age is above ``step_s``, the estimate starts again from
that message (counted in :attr:`StampClock.steps`); a message merely reordered in transit is
older than the newest by about as much as it was delayed, so only one already too old to use
is taken for a step, and the next normal message lowers D again at once.

The newest stamp again means the sender's clock is held (the plant repeats its first
stamp until the first command acts, then its time starts there): that message gets age 0 and
D becomes its d, so the states after the hold are judged from where the sender's time
resumed, not as old by the hold's length.

The first message cannot be judged: it gets age 0 and its d is the first D (a first message
that was itself delayed only makes D too high until a faster one comes, which is at once).

Local times must come from a monotonic clock (``time.monotonic()``): a local clock that steps
would be taken for a change of the offset. A local time that goes back is treated as no time
passing.
"""
from __future__ import annotations

import math

NS_PER_S = 1_000_000_000
DEFAULT_RISE = 1e-3      # s/s: above any clock-rate difference of real hosts (NTP: 500 ppm)
DEFAULT_STEP_S = 0.1     # a stamp going back this old is a clock step, not a reordering


class StampClock:
    """Estimates the stamp-to-local clock offset while running; gives the age of messages.

    Parameters
    ----------
    rise : float
        ρ, how fast (s per s of local time) the offset estimate may rise (module docstring).
    step_s : float
        A stamp older than the newest seen, with an age above this (s), is a clock stepped
        back: the estimate starts again from it.

    Raises
    ------
    ValueError
        For a negative or non-finite ``rise`` or a ``step_s`` not > 0.
    """

    def __init__(self, rise: float = DEFAULT_RISE, step_s: float = DEFAULT_STEP_S):
        rise = float(rise)
        if not (math.isfinite(rise) and rise >= 0):
            raise ValueError(f'rise must be a finite number of s per s >= 0, got {rise!r}')
        self.rise = rise
        self.step_s = step_s
        self.reset()

    @property
    def step_s(self) -> float:
        """The age (s) above which a stamp going back is taken for a clock step."""
        return self._step_ns / NS_PER_S

    @step_s.setter
    def step_s(self, step_s: float) -> None:
        step_s = float(step_s)
        if not (math.isfinite(step_s) and step_s > 0):
            raise ValueError(f'step_s must be a finite number of seconds > 0, got {step_s!r}')
        self._step_ns = round(step_s * NS_PER_S)

    def reset(self) -> None:
        """Forget the estimate (the next message is a first one again)."""
        self._floor_ns: int | None = None     # D, integer ns of local − stamp (exact)
        self._local_ns: int | None = None     # local time of the last message
        self._newest_ns: int | None = None    # newest stamp seen
        self.samples = 0
        self.steps = 0
        self.last_age_s: float | None = None

    @property
    def offset_s(self) -> float | None:
        """D (s): local time minus stamp of the least-delayed messages; None before any."""
        return None if self._floor_ns is None else self._floor_ns / NS_PER_S

    def observe(self, stamp_ns: int, local_s: float) -> float:
        """Take one message's stamp and local receive time; its age (s, >= 0).

        Parameters
        ----------
        stamp_ns : int
            The message's stamp, integer ns on the sender's clock.
        local_s : float
            When it was received (or is being acted on), s of the local monotonic clock.
        """
        stamp_ns = int(stamp_ns)
        local_ns = round(float(local_s) * NS_PER_S)
        d = local_ns - stamp_ns
        if self._floor_ns is None:
            self._start(stamp_ns, local_ns, d)
            return 0.0
        floor = self._floor_ns + round(self.rise * max(0, local_ns - self._local_ns))
        age_ns = d - floor
        if stamp_ns < self._newest_ns and age_ns > self._step_ns:
            self.steps += 1
            self._start(stamp_ns, local_ns, d)
            return 0.0
        self.samples += 1
        if stamp_ns == self._newest_ns:
            # The newest stamp again: the sender's clock is held (a held start repeats its
            # first stamp until the first command acts, and its time starts there), so the
            # offset moves with the local clock, and the states after the hold are not old.
            self._floor_ns = d
            self._local_ns = max(self._local_ns, local_ns)
            self.last_age_s = 0.0
            return 0.0
        self._floor_ns = min(floor, d)
        self._local_ns = max(self._local_ns, local_ns)
        if stamp_ns > self._newest_ns:
            self._newest_ns = stamp_ns
        age = max(0.0, age_ns / NS_PER_S)
        self.last_age_s = age
        return age

    def age(self, stamp_ns: int, local_s: float) -> float | None:
        """The age (s) a message would have now, without taking it; None before any."""
        if self._floor_ns is None:
            return None
        local_ns = round(float(local_s) * NS_PER_S)
        floor = self._floor_ns + round(self.rise * max(0, local_ns - self._local_ns))
        return max(0.0, (local_ns - int(stamp_ns) - floor) / NS_PER_S)

    def _start(self, stamp_ns: int, local_ns: int, d: int) -> None:
        self._floor_ns = d
        self._local_ns = local_ns
        self._newest_ns = stamp_ns
        self.samples += 1
        self.last_age_s = 0.0


class AgeLimit:
    """Accept a message only when its age by a :class:`StampClock` is at most ``max_age_s``.

    What the plant (the arm's driver) applies to each command, on its DDS source timestamp
    (rclpy passes it to a two-argument subscription callback as ``info['source_timestamp']``):
    a command delivered late (queued in a host's kernel while the link was down, repaired by
    a reliable writer) is refused instead of applied, whatever the two hosts' clocks (the
    offset is estimated). Not for lockstep, where the plant waits for each command and none
    can be late.

    Parameters
    ----------
    max_age_s : float
        The largest age accepted (s), > 0.
    rise : float
        As :class:`StampClock`.

    Attributes
    ----------
    accepted, refused : int
        Counts. ``last_age_s`` is the age of the last message checked.
    """

    def __init__(self, max_age_s: float, rise: float = DEFAULT_RISE):
        max_age_s = float(max_age_s)
        if not (math.isfinite(max_age_s) and max_age_s > 0):
            raise ValueError(f'max_age_s must be a finite number of seconds > 0, got '
                             f'{max_age_s!r}')
        self.max_age_s = max_age_s
        self.clock = StampClock(rise=rise, step_s=max_age_s)
        self.accepted = self.refused = 0
        self.last_age_s: float | None = None

    def accept(self, stamp_ns: int, local_s: float) -> bool:
        """Whether the message stamped ``stamp_ns`` (sender's clock), received at ``local_s``
        (local monotonic clock), is young enough to use."""
        age = self.clock.observe(stamp_ns, local_s)
        self.last_age_s = age
        if age > self.max_age_s:
            self.refused += 1
            return False
        self.accepted += 1
        return True
