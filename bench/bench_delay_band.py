"""The band of stable TDE gains with an actuation delay, and its check on ANAT-3 (docs/delay.md).

Run by hand::

    python bench/bench_delay_band.py            # table, bench/results/delay_band.json,
                                                # docs/figures/delay_band.png
    python bench/bench_delay_band.py --no-arm   # the bands only (seconds)

Bands: :func:`anat_control.tuning.delay_band.stable_band` at 100 Hz and 1 kHz, d = 0, 1, 2,
λ1 = 5, λ3 = 30, for c = λ1 (the terminal term faded or bounded away), c = 20 and c = 45
(λ1 + ANAT-3's ``terminal_gain_limit`` of 40/s), for the four variants (A ``commanded``,
B ``delayed``, C ``predicted``, C′ ``held_acceleration``, the law's ``predict``).

Bounds on ``terminal_gain_limit`` for the arm files' ranges of r: with M̄ as the file has
it (:func:`~anat_control.tuning.delay_band.terminal_gain_bound`) and with a common factor
on M̄ left free (:func:`~anat_control.tuning.delay_band.scaled_gain_bound`).

Arm check: ANAT-3 held at q0 = (0.6, −0.4, 0.5) by TDC with the gains of the loop at c = λ1
(``K_d = c + λ3``, ``K_p = c λ3``: exactly the PD law of docs/hold.md §2.1), M̄ = s ·
diag(M(q0)), in the package's simulator with ``Scenario(delay_samples=d)`` (the torque sent
at sample k applied over [t_{k+d}, t_{k+d+1}], the gravity torque at q0 before the first) and
the law's options for A, B and C′ (C, which the law does not implement, emulated on top of
``tde_torque: measured``). The band predicts the scales s
whose every mode r = s · e (e the eigenvalues of M(q0)⁻¹ diag M(q0)) is stable; the run finds
the edges of s by bisection on the sign of the measured growth rate of |q − q0|.
"""
from __future__ import annotations

import argparse
import collections
import math
from pathlib import Path
import time

from common import git_commit, machine_info, utc_date, write_json
import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from anat_control.arms import load_arm  # noqa: E402
from anat_control.laws import LawSettings  # noqa: E402
from anat_control.sim.plant import Plant, SampleClock  # noqa: E402
from anat_control.sim.scenario import Scenario  # noqa: E402
from anat_control.sim.simulate import reference_of, scenario_law  # noqa: E402
from anat_control.tuning.delay_band import (  # noqa: E402
    VARIANTS,
    pure_tde_limit,
    scaled_gain_bound,
    stable_band,
    terminal_gain_bound,
)
from anat_control.tuning.rule import tde_gains  # noqa: E402

ROOT = Path(__file__).resolve().parent
RESULTS = ROOT / 'results'
FIGURES = ROOT.parent / 'docs' / 'figures'

LAMBDA1, LAMBDA3 = 5.0, 30.0
RATES = (100.0, 1000.0)
DELAYS = (0, 1, 2)
C_VALUES = (5.0, 20.0, 45.0)
Q0 = (0.6, -0.4, 0.5)
START_ERROR = 1e-4     # rad on every joint: excites every mode
RUN_S = 30.0           # simulated time of one hold (3000 samples at 100 Hz)
GROWN = 100.0          # a deviation of GROWN × START_ERROR has left the linear range
# The range of r = eig(M(q)⁻¹M̄) over each arm's reference and hold pose with its file's M̄
# (docs/hold.md §6), for the bound on terminal_gain_limit with a delay; 'exact' is M̄ = M.
ARM_RANGES = {'anat3': (0.216, 1.265), 'ur5e': (0.150, 1.006), 'panda': (0.120, 1.065),
              'exact': (1.0, 1.0)}
# The arm checks: (rate, d) at c = λ1.
ARM_CASES = ((100.0, 1), (100.0, 2), (1000.0, 1))


def band_table() -> list[dict]:
    rows = []
    for rate in RATES:
        for delay in DELAYS:
            for c in C_VALUES:
                for variant in VARIANTS:
                    low, high = stable_band(1.0 / rate, LAMBDA1, LAMBDA3, c=c,
                                            delay_samples=delay, variant=variant)
                    rows.append({'rate_hz': rate, 'delay_samples': delay, 'c': c,
                                 'variant': variant, 'r_low': low, 'r_high': high})
    return rows


def gain_bound_table() -> list[dict]:
    """The largest terminal_gain_limit G for each arm's range of r, rate, d and variant."""
    return [{'arm': arm, 'rate_hz': rate, 'delay_samples': delay, 'variant': variant,
             'G_bound': terminal_gain_bound(LAMBDA1, LAMBDA3, 1.0 / rate, gains, delay,
                                            variant)}
            for arm, gains in ARM_RANGES.items() for rate in RATES for delay in DELAYS
            for variant in VARIANTS]


def scaled_bound_table() -> list[dict]:
    """The largest G when a common factor f on each arm file's M̄ is free, and that f
    (d = 1, 2; G capped at 1/h)."""
    rows = []
    for arm, gains in ARM_RANGES.items():
        if arm == 'exact':      # M̄ = M has no spread: f = 1 is the best, terminal_gain_bound
            continue
        for rate in RATES:
            for delay in DELAYS[1:]:
                for variant in VARIANTS:
                    bound, scale = scaled_gain_bound(LAMBDA1, LAMBDA3, 1.0 / rate, gains,
                                                     delay, variant)
                    rows.append({'arm': arm, 'rate_hz': rate, 'delay_samples': delay,
                                 'variant': variant, 'G_bound': bound, 'm_bar_factor': scale,
                                 'G_cap': rate})
    return rows


# --- the arm ----------------------------------------------------------------------------

# The law's options for each variant (anat_control.laws.tde): C has none, the run emulates it.
LAW_OPTIONS = {'commanded': {'tde_torque': 'commanded'},
               'delayed': {'tde_torque': 'delayed'},
               'predicted': {'tde_torque': 'measured'},
               'held_acceleration': {'tde_torque': 'delayed', 'delay_compensation': 'predict'}}


def hold_scenario(rate: float, delay: int, run_s: float = RUN_S) -> Scenario:
    """ANAT-3 held at :data:`Q0` from :data:`START_ERROR` off it, each command applied
    ``delay`` samples late (the gravity torque at q0 before the first), no disturbance."""
    q0 = np.array(Q0)
    return Scenario(name='delay_band', duration=run_s, control_period=1.0 / rate,
                    arm='anat3', disturbance_scale=0.0, q0=tuple(q0 + START_ERROR),
                    reference={'kind': 'quintic', 'start': Q0, 'goal': Q0, 'duration': 1.0,
                               't_start': 0.0},
                    delay_samples=delay,
                    initial_effort=tuple(load_arm('anat3').gravity(q0).tolist()))


def hold_settings(scale: float, delay: int, variant: str, c: float = LAMBDA1) -> LawSettings:
    """TDC with the loop's PD gains at c, M̄ = s · diag M(q0), and the variant's options."""
    mass = load_arm('anat3').mass_matrix(np.array(Q0))
    return LawSettings(law='tdc', tdc_kd=c + LAMBDA3, tdc_kp=c * LAMBDA3,
                       m_bar=(scale * np.diag(mass)).tolist(), command_delay_samples=delay,
                       **LAW_OPTIONS[variant])


def hold_deviation(scale: float, rate: float, delay: int, variant: str, c: float = LAMBDA1,
                   run_s: float = RUN_S, stop_at: float = GROWN * START_ERROR) -> np.ndarray:
    """max_j |q_j − q0_j| after each sample of the hold, until it reaches ``stop_at``.

    The loop of :func:`anat_control.sim.simulate.simulate` (its Plant, clock, law and
    reference, the effort the plant applied reported to the law), stopped once the deviation
    has left the linear range. A, B and C′ are the law's own options; C (``predicted``), which
    the law does not implement, takes B's T_k from the reported effort (``tde_torque
    measured``) and adds to TDC's torque the PD law's change for the state predicted at
    t_{k+d} with the law's own Ĥ_k and M̄ over the commands in flight (TDC is linear in the
    state).
    """
    scenario = hold_scenario(rate, delay, run_s)
    settings = hold_settings(scale, delay, variant, c)
    plant, clock = Plant(scenario), SampleClock(scenario)
    law = scenario_law(scenario, settings, plant.n_joints)
    reference = reference_of(scenario)
    q0 = np.array(Q0)
    m_bar = np.asarray(settings.m_bar)
    kd, kp = settings.tdc_kd, settings.tdc_kp
    in_flight = collections.deque(np.array(scenario.initial_effort) for _ in range(delay))
    h = scenario.control_period
    deviation = np.empty(scenario.steps)
    for k in range(scenario.steps):
        t = plant.time
        q, dq = plant.measure()
        q_d, dq_d, ddq_d, _ = reference.evaluate(t)
        tau = law.update(t, q, dq, q_d, dq_d, ddq_d, effort=plant.applied)
        if variant == 'predicted' and k > 0 and delay > 0:
            h_hat = law.signals['h_hat']
            q_pred, dq_pred = q.copy(), dq.copy()
            for sent in in_flight:                     # τ_{k−d}, …, τ_{k−1}, oldest first
                accel = (sent - h_hat) / m_bar
                q_pred += dq_pred * h + 0.5 * accel * h * h
                dq_pred += accel * h
            tau = tau + m_bar * (-kd * (dq_pred - dq) - kp * (q_pred - q))
        if delay:
            in_flight.append(tau)
            in_flight.popleft()
        plant.advance(tau, clock.next_period_ns())
        deviation[k] = np.max(np.abs(plant.q - q0))
        if not deviation[k] < stop_at:                 # grown out of the linear range
            return deviation[:k + 1]
    return deviation


def hold_growth(scale: float, rate: float, delay: int, variant: str, c: float = LAMBDA1,
                run_s: float = RUN_S) -> float:
    """Growth rate (1/sample) of max_j |q_j − q0_j| of ANAT-3 held at :data:`Q0`
    (:func:`hold_deviation`).

    The rate compares the largest deviation over the last tenth of the run with that over
    the sixth tenth: > 0 when the hold is unstable. A run stops once the deviation reaches
    ``GROWN × START_ERROR`` (the rate is then that of the growth so far); one that decays
    below ``START_ERROR / GROWN`` takes the rate of its whole decay (roundoff is flat).
    """
    deviation = hold_deviation(scale, rate, delay, variant, c, run_s)
    samples = round(run_s * rate)
    if len(deviation) < samples:                       # stopped: grown
        last = deviation[-1]
        return math.log(last / START_ERROR) / len(deviation) if last < math.inf else math.inf
    tenth = samples // 10
    late = deviation[-tenth:].max()
    if late < START_ERROR / GROWN:                    # decayed towards roundoff
        return math.log(late / START_ERROR) / samples
    return math.log(late / deviation[-5 * tenth:-4 * tenth].max()) / (4 * tenth)


def mode_gains() -> np.ndarray:
    """The eigenvalues e of M(q0)⁻¹ diag(M(q0)) for ANAT-3: M̄ = s · diag M(q0) puts its
    modes at r = s · e."""
    mass = load_arm('anat3').mass_matrix(np.array(Q0))
    return tde_gains(mass[None], np.diag(mass))[0]


def simulated_edge(stable_scale: float, unstable_scale: float, rate: float, delay: int,
                   variant: str, steps: int) -> float:
    """Bisection (in log s) between a stable and an unstable scale."""
    for _ in range(steps):
        mid = math.sqrt(stable_scale * unstable_scale)
        if hold_growth(mid, rate, delay, variant) < 0:
            stable_scale = mid
        else:
            unstable_scale = mid
    return math.sqrt(stable_scale * unstable_scale)


def arm_check() -> list[dict]:
    gains = mode_gains()
    rows = []
    for rate, delay in ARM_CASES:
        steps = 8 if rate > 100 else 11
        for variant in VARIANTS:
            low, high = stable_band(1.0 / rate, LAMBDA1, LAMBDA3, delay_samples=delay,
                                    variant=variant)
            row = {'rate_hz': rate, 'delay_samples': delay, 'variant': variant,
                   'mode_gains': gains.tolist(), 'r_low': low, 'r_high': high}
            if math.isnan(low) or low / gains[0] >= high / gains[-1]:
                # no scale puts every mode in the band: the hold must grow at every s tried
                trial = [0.05, 0.1, 0.2, 0.4, 0.8, 1.6]
                row['predicted_s'] = None
                row['growth_at_s'] = {s: hold_growth(s, rate, delay, variant) for s in trial}
            else:
                s_low, s_high = low / gains[0], high / gains[-1]
                row['predicted_s'] = [s_low, s_high]
                row['simulated_s'] = [
                    simulated_edge(s_low * 1.25, s_low / 1.25, rate, delay, variant, steps),
                    simulated_edge(s_high / 1.1, s_high * 1.1, rate, delay, variant, steps)]
            rows.append(row)
            print(_arm_line(row), flush=True)
    return rows


def _arm_line(row: dict) -> str:
    head = f'{row["rate_hz"]:6.0f} Hz  d={row["delay_samples"]}  {row["variant"]:<17}'
    if row['predicted_s'] is None:
        growth = ', '.join(f's={s:g}: {g:+.2e}' for s, g in row['growth_at_s'].items())
        return f'{head} no s predicted; growth/sample {growth}'
    (p_low, p_high), (s_low, s_high) = row['predicted_s'], row['simulated_s']
    return (f'{head} s predicted {p_low:.4f}-{p_high:.4f}  simulated {s_low:.4f}-{s_high:.4f}'
            f'  ({100 * (s_low / p_low - 1):+.1f} %, {100 * (s_high / p_high - 1):+.1f} %)')


# --- figure -----------------------------------------------------------------------------

def figure(path: Path) -> None:
    cs = np.geomspace(2.0, 300.0, 28)
    colours = {'commanded': 'tab:red', 'delayed': 'tab:blue', 'predicted': 'tab:green',
               'held_acceleration': 'tab:purple'}
    names = {'commanded': 'A commanded', 'delayed': 'B delayed', 'predicted': 'C predicted',
             'held_acceleration': "C′ held accel. (predict)"}
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True)
    for ax, rate in zip(axes, RATES, strict=True):
        h = 1.0 / rate
        for delay, style in ((0, '-'), (1, '-'), (2, '--')):
            for variant in (VARIANTS[:1] if delay == 0 else VARIANTS):
                edges = np.array([stable_band(h, LAMBDA1, LAMBDA3, c=c, delay_samples=delay,
                                              variant=variant, grid=600) for c in cs])
                colour = 'black' if delay == 0 else colours[variant]
                label = 'd = 0 (hold.md)' if delay == 0 else f'd = {delay}, {names[variant]}'
                ax.plot(cs, edges[:, 0], style, color=colour, label=label, lw=1.3)
                ax.plot(cs, edges[:, 1], style, color=colour, lw=1.3)
        ax.axvline(LAMBDA1, color='grey', lw=0.8, ls=':')
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_xlabel('c (1/s): λ1 plus the terminal term\'s local gain')
        ax.set_title(f'{rate:g} Hz, λ3 = {LAMBDA3:g}: stable r between the two lines')
        ax.grid(True, which='both', alpha=0.3)
    axes[0].set_ylabel('r = eigenvalue of M⁻¹M̄')
    axes[0].set_ylim(1e-3, 2.5)
    axes[1].legend(fontsize=7, loc='lower right', ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--no-arm', action='store_true', help='skip the ANAT-3 check')
    parser.add_argument('--out', type=Path, default=RESULTS / 'delay_band.json')
    parser.add_argument('--figure', type=Path, default=FIGURES / 'delay_band.png')
    args = parser.parse_args(argv)
    started = time.perf_counter()

    rows = band_table()
    print(f'{"rate":>6} {"d":>2} {"c":>5}  ' + '  '.join(f'{v[:17]:>17}' for v in VARIANTS))
    for i in range(0, len(rows), len(VARIANTS)):
        group = rows[i:i + len(VARIANTS)]
        first = group[0]
        cells = '  '.join(f'{g["r_low"]:7.4f} - {g["r_high"]:6.4f}' if math.isfinite(g['r_low'])
                          else f'{"empty":>17}' for g in group)
        print(f'{first["rate_hz"]:6.0f} {first["delay_samples"]:2d} {first["c"]:5.0f}  {cells}')
    pure = {d: {v: pure_tde_limit(d, v) for v in VARIANTS} for d in DELAYS}
    print('TDE alone (v = 0), largest stable r: ' +
          ', '.join(f'd={d}: {pure[d]["commanded"]:.4f} (commanded), 2 (the others)'
                    for d in DELAYS))

    bounds = gain_bound_table()
    print('largest terminal_gain_limit G (1/s) for the arm files\' range of r '
          '(' + ' / '.join(VARIANTS) + '):')
    for i in range(0, len(bounds), len(VARIANTS)):
        group = bounds[i:i + len(VARIANTS)]
        print(f'  {group[0]["arm"]:<6} {group[0]["rate_hz"]:6.0f} Hz  '
              f'd={group[0]["delay_samples"]}  '
              + ' / '.join(f'{g["G_bound"]:7.1f}' for g in group))

    scaled = scaled_bound_table()
    print('the same with a free factor f on M̄: G (1/s) at f (capped at 1/h), '
          + ' / '.join(VARIANTS))
    for i in range(0, len(scaled), len(VARIANTS)):
        group = scaled[i:i + len(VARIANTS)]
        print(f'  {group[0]["arm"]:<6} {group[0]["rate_hz"]:6.0f} Hz  '
              f'd={group[0]["delay_samples"]}  '
              + ' / '.join(f'{g["G_bound"]:7.1f} at {g["m_bar_factor"]:5.2f}' for g in group))

    arm = [] if args.no_arm else arm_check()
    figure(args.figure)
    write_json(args.out, {
        'benchmark': 'delay_band', 'date': utc_date(), 'git_commit': git_commit(),
        'machine': machine_info(affinity=False),
        'config': {'lambda1': LAMBDA1, 'lambda3': LAMBDA3, 'rates_hz': RATES,
                   'delays': DELAYS, 'c': C_VALUES, 'arm': 'anat3', 'q0': Q0,
                   'start_error_rad': START_ERROR, 'run_s': RUN_S},
        'bands': rows, 'pure_tde_limit': pure, 'arm_ranges': ARM_RANGES,
        'terminal_gain_bounds': bounds, 'scaled_gain_bounds': scaled, 'arm_check': arm,
        'wall_s': time.perf_counter() - started})
    print(f'wrote {args.out} and {args.figure}')


if __name__ == '__main__':
    main()
