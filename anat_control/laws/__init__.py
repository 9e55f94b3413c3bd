"""NTSOSM-TDE and the comparison laws SMC-TDE and TDC, in discrete time.

All laws share the time delay estimate of eq. (15), ``Ĥ_k = τ_{k−1} − M̄ a_k``, and differ
in the commanded acceleration v_k that ``τ_k = Ĥ_k + M̄ v_k`` (eq. 18) adds:

* NTSOSM-TDE (:mod:`.ntsosm`): ``v_k = ∫u_k = W_k − c − K Φ_k`` (eqs. 4, 7, 9, 13, 14 in
  closed form), with ``W = q̈_d − λ1 ε̇ − λ2 E − λ3 σ``.
* SMC-TDE (:mod:`.smc`, Kali 2015): ``v_k = q̈_d − λ ε̇ − K sign(s)``, ``s = ε̇ + λ ε``.
* TDC (:mod:`.tdc`, Youcef-Toumi & Ito 1990): ``v_k = q̈_d − K_d ε̇ − K_p ε``.

At the first sample there is no TDE term: ``τ_0 = τ_init + M̄ v_0``. The optional low-pass of
eqs. (28)-(30) and the effort limits act on τ_k before it is sent; the torque sent is the one
fed back as τ_{k−1} (or whatever :meth:`TdeLaw.applied` reports instead). All of that is
:mod:`.tde`, one numba kernel for a single arm (arrays of shape (n,)) and a batch of B arms
(shape (B, n)), so the offline simulator, the Monte-Carlo batch and the controller node run
the very same arithmetic. Laws are found by name in :mod:`.registry`; every setting is
defined once, as a :class:`~anat_control.params.Param`, in :data:`LAW_PARAMETERS`.
"""
from __future__ import annotations

from dataclasses import asdict, field, make_dataclass, replace
import math

import numba
import numpy as np

from ..json_values import inf_from_none
from ..params import Param
from ..settings import check_known_keys
from . import tde
from .ntsosm import INTEGRATION_CONSTANTS
from .registry import LAW_MODULES, LAW_PARAMETERS, LAWS, get_law
from .supervisor import Supervisor
from .tde import ACCEL_ESTIMATES, BAD_INPUT, BAD_OUTPUT, BAD_STEP, OK, SIGNALS

__all__ = ['ACCEL_ESTIMATES', 'BAD_INPUT', 'BAD_OUTPUT', 'BAD_STEP', 'INTEGRATION_CONSTANTS',
           'LAWS', 'LAW_MODULES', 'LAW_PARAMETERS', 'OK', 'SIGNALS', 'LawError', 'LawSettings',
           'TdeLaw', 'get_law', 'make_law', 'warm_up']


def _per_joint(param: Param, value, n: int) -> np.ndarray:
    """``value`` (one number or n) validated by ``param``, as an array of n."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):  # let the Param say what is wrong, by name
        array = None
    if array is not None and array.ndim == 0:
        checked = param.validate(float(array))
    else:
        checked = param.validate(value if array is None else array.tolist(), n_joints=n)
    return np.broadcast_to(np.asarray(checked, dtype=float), (n,)).copy()


def _scalar(param: Param, value) -> float:
    """A scalar setting as the kernel takes it: a number, or the index of a choice."""
    checked = param.validate(value)
    return float(param.choices.index(checked)) if param.choices else float(checked)


class _LawSettingsMethods:
    """The methods of :class:`LawSettings` (whose fields come from LAW_PARAMETERS)."""

    @classmethod
    def from_dict(cls, values: dict) -> LawSettings:
        """Settings from a mapping (YAML, JSON); ``null`` effort limits mean none (inf)."""
        check_known_keys(cls, values, 'law setting')
        limits = values.get('effort_limits', math.inf)
        if limits is None or isinstance(limits, list):  # JSON writes inf as null
            values = {**values, 'effort_limits': inf_from_none(limits)}
        return cls(**values)

    def to_dict(self) -> dict:
        """Plain Python values (lists for per-joint arrays); inf stays inf."""
        return {k: (np.asarray(v).tolist() if not isinstance(v, str) else v)
                for k, v in asdict(self).items()}

    def replace(self, **changes) -> LawSettings:
        return replace(self, **changes)

    def arrays(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Validate every setting for n joints (the error names the field); return the
        kernel's gain matrix (G, n) and scalars (S,) of the chosen law, in its layouts."""
        checked = {}
        for param in LAW_PARAMETERS:  # every law's settings, not only the chosen law's
            value = getattr(self, param.name)
            checked[param.name] = _per_joint(param, value, n) if param.type == 'per_joint' \
                else _scalar(param, value)
        law = get_law(self.law)  # its layouts name its settings (checked by the registry)
        gains = np.stack([checked[name] for name in law.GAINS._fields])
        scalars = np.array([checked[name] for name in law.SCALARS._fields])
        return gains, scalars


def _settings_doc() -> str:
    lines = ['Gains and options of the laws, with the paper\'s defaults (Section 4.3).', '',
             'Fields are :data:`LAW_PARAMETERS` (keyword arguments only). Per-joint entries take',
             'one number (all joints) or a list of n. :meth:`arrays` validates them and names',
             'the offending field in its error.', '', 'Attributes', '----------']
    for param in LAW_PARAMETERS:
        lines.append(f'{param.name} : {param.description} (default {param.default!r}).')
    return '\n'.join(lines)


_FIELD_TYPES = {'per_joint': object, 'float': float, 'int': int, 'bool': bool, 'str': str}
LawSettings = make_dataclass(
    'LawSettings',
    [(p.name, _FIELD_TYPES[p.type], field(default=p.default)) for p in LAW_PARAMETERS],
    bases=(_LawSettingsMethods,), frozen=True, kw_only=True,
    namespace={'__doc__': _settings_doc(), '__module__': __name__})


class LawError(ValueError):
    """A sample the law refused; its state is as it was before the sample."""


class TdeLaw:
    """A TDE-based law (any of :data:`LAWS`) for one arm or a batch of arms.

    Parameters
    ----------
    settings : LawSettings
    n_joints : int
    batch : int, optional
        Number of arms stepped together; inputs then have shape (batch, n).
    inertia_model : callable, optional
        ``q -> M(q)`` (n, n) of the arm's model (an :class:`~anat_control.arms.base.ArmModel`'s
        ``mass_matrix``), needed for ``m_bar_source`` ``model``: M̄ is then
        ``m_bar_model_scale · diag(M(q_k))`` at every sample.

    Notes
    -----
    ``update`` takes t in seconds; only differences of t matter (t counts from the first
    sample), so pass times relative to a nearby origin to keep float precision.
    """

    def __init__(self, settings: LawSettings, n_joints: int, batch: int | None = None,
                 inertia_model=None):
        if int(n_joints) < 1:
            raise ValueError(f'n_joints must be >= 1, got {n_joints!r}')
        if batch is not None and int(batch) < 1:
            raise ValueError(f'batch must be >= 1 (or None), got {batch!r}')
        self.n_joints = int(n_joints)
        self.batch = batch
        self._lead = () if batch is None else (int(batch),)
        self._settings = None
        self.inertia_model = inertia_model
        self.supervisor: Supervisor | None = None
        self.configure(settings)

    @property
    def settings(self) -> LawSettings:
        return self._settings

    @property
    def name(self) -> str:
        return self._settings.law

    @property
    def samples(self) -> int:
        """Samples accepted since the last reset (of the first arm, for a batch)."""
        return int(self._clock.reshape(-1, len(tde.CLOCK))[0, tde.CLOCK.count])

    def configure(self, settings: LawSettings) -> None:
        """Adopt new settings (validated first: a bad value leaves the law as it was).

        Gains take effect at the next sample; a change of law also resets the state.
        """
        gains, scalars = settings.arrays(self.n_joints)
        law = get_law(settings.law)
        if settings.m_bar_source == 'model' and self.inertia_model is None:
            raise ValueError('m_bar_source model needs the arm model (inertia_model): give the '
                             'controller a model_file or robot_description')
        if settings.supervisor != 'off' and self.batch is not None:
            raise ValueError('the supervisor runs on a single arm, not a batch')
        if settings.estimate_delay and settings.tde_torque == 'measured' \
                and self.batch is not None:
            raise ValueError('estimate_delay runs on a single arm, not a batch')
        changed_law = self._settings is None or settings.law != self._settings.law
        self._settings, self._gains, self._scalars = settings, gains, scalars
        if changed_law:
            self._law = law
            self._step_row, self._step_batch = law.step_row, law.step_batch
            self._state = np.zeros(self._lead + (len(law.STATE), self.n_joints))
            self._clock = np.zeros(self._lead + (len(tde.CLOCK),))
            self._out = np.full(self._lead + (len(law.OUT), self.n_joints), math.nan)
            self._status = np.zeros(self._lead or (1,), dtype=np.int64)
            self._tau = self._out[..., tde.OUT.tau, :]  # a view: the torques of the sample
        if settings.supervisor == 'off':
            self.supervisor = None
        elif self.supervisor is None:
            self.supervisor = Supervisor(settings, self.n_joints)
        else:
            self.supervisor.configure(settings)
        self._from_model = settings.m_bar_source == 'model'
        self._model_scale = float(settings.m_bar_model_scale)
        self._delay = int(settings.command_delay_samples)
        self._tde_torque = settings.tde_torque
        self._estimating = bool(settings.estimate_delay) and settings.tde_torque == 'measured'
        if self._estimating:
            self._delay_mismatch = np.zeros(tde.MAX_DELAY_SAMPLES + 1)

    def reset(self) -> None:
        """Forget every past sample: the next one is a first sample again (a supervisor
        keeps the M̄ it lowered)."""
        self._state[...] = 0.0
        self._clock[...] = 0.0
        self._out[...] = math.nan
        if self.supervisor is not None:
            self.supervisor.reset()

    #: Forgetting factor of the delay estimate's mismatch sums (about 50 samples).
    DELAY_MEMORY = 0.98

    def _estimate_delay(self, effort) -> None:
        """``estimate_delay``: the lag d whose command, sent d + 1 samples ago, matches the
        reported effort best, by forgetting sums of |effort − τ_{k−1−d}|; a lag replaces the
        one in use only when its sum is below half of the other's (one bad sample does not
        switch it). Sets the kernel's ``command_delay_samples``."""
        sent = self._state[tde.STATE.sent1:tde.STATE.sent1 + tde.MAX_DELAY_SAMPLES + 1]
        best = _best_delay(sent, effort, self._delay_mismatch, self.DELAY_MEMORY, self._delay)
        if best != self._delay:
            self._delay = best
            self._scalars[tde.SCALARS.command_delay_samples] = best

    @property
    def delay_samples(self) -> int:
        """The actuation delay in use (command_delay_samples, or its estimate)."""
        return self._delay

    def _acted(self) -> np.ndarray:
        """The torque eq. (15) will take as having acted over the last period (tde._acted)."""
        if self._tde_torque == 'delayed':
            return self._state[tde.STATE.sent1 + self._delay]
        return self._state[tde.STATE.tau]

    def _set_m_bar_for(self, t, q, dq) -> None:
        """M̄ of this sample: from the model at q, and as the supervisor has lowered it."""
        supervisor = self.supervisor
        if supervisor is not None and self.samples > 0:
            h = float(t) - self._clock[tde.CLOCK.t_prev]
            if h > 0:
                accel = (np.asarray(dq, dtype=float) - self._state[tde.STATE.dq1]) / h
                supervisor.delay = self._delay
                supervisor.observe(float(t), h, self._acted(), accel,
                                   self._state[tde.STATE.sent1])
        if self._from_model:
            m_bar = self._model_scale * np.diagonal(self.inertia_model(q))
            if supervisor is not None:
                m_bar = supervisor.apply_to(m_bar)
            self.set_m_bar(m_bar)
        elif supervisor is not None:
            self._gains[tde.GAINS.m_bar] = supervisor.m_bar

    def update(self, t, q, dq, q_d, dq_d, ddq_d, effort=None) -> np.ndarray:
        """Torque for the sample at time t (s); shape (n,) or (batch, n).

        ``effort`` is the joint effort the driver reports with this state (the torque that
        acted over the last period), same shape as q; used only with ``tde_torque``
        ``measured``, where it is eq. (15)'s τ (a joint whose effort is not finite, or no
        effort at all, keeps the command sent instead).

        Raises
        ------
        LawError
            For a non-finite input, a time not after the previous sample, or a torque that
            would not be finite; the law's state is then unchanged.
        """
        fed_back = self._state[..., tde.STATE.tau, :]
        replaced = None
        if effort is not None and self._tde_torque == 'measured':
            effort = np.asarray(effort, dtype=float)
            if effort.shape != fed_back.shape:
                raise LawError(f'effort must have shape {fed_back.shape}, got {effort.shape}')
            if self._estimating and self.samples > 0:
                self._estimate_delay(effort)
            replaced = fed_back.copy()
            np.copyto(fed_back, effort, where=np.isfinite(effort))
        if self.batch is None:
            if self.supervisor is not None or self._from_model:
                self._set_m_bar_for(t, q, dq)
            status = self._step_row(self._gains, self._scalars, self._state, self._clock,
                                    float(t), q, dq, q_d, dq_d, ddq_d, self._out)
            if status:  # not OK
                if replaced is not None:
                    fed_back[...] = replaced
                raise LawError(f'sample at t={float(t):.9g} s refused: '
                               f'{tde.STATUS_TEXT[status]}')
            return self._tau.copy()
        self._step_batch(self._gains, self._scalars, self._state, self._clock, float(t), q, dq,
                         q_d, dq_d, ddq_d, self._out, self._status)
        if np.any(self._status != OK):
            bad = np.flatnonzero(self._status != OK)
            if replaced is not None:
                fed_back[bad] = replaced[bad]
            raise LawError(f'sample at t={float(t):.9g} s refused for arm(s) {bad.tolist()}: '
                           f'{tde.STATUS_TEXT[int(self._status[bad[0]])]}')
        return self._tau.copy()

    @property
    def m_bar(self) -> np.ndarray:
        """The M̄ diagonal in effect (n,), a copy: the setting, or what :meth:`set_m_bar`
        last gave."""
        return self._gains[tde.GAINS.m_bar].copy()

    def set_m_bar(self, m_bar) -> None:
        """Use this M̄ diagonal (n,) from the next sample on, without changing the settings:
        for an M̄ taken from a model at each sample, or lowered by a supervisor. The next
        :meth:`configure` puts the setting back.

        Raises
        ------
        LawError
            Unless every value is finite and > 0, with shape (n,).
        """
        m_bar = np.asarray(m_bar, dtype=float)
        if m_bar.shape != (self.n_joints,) or not np.all(np.isfinite(m_bar)) \
                or not np.all(m_bar > 0):
            raise LawError(f'M̄ must be {self.n_joints} finite values > 0, got {m_bar!r}')
        self._gains[tde.GAINS.m_bar] = m_bar

    def applied(self, tau) -> None:
        """Report the torque actually applied for the last sample (fed back as τ_{k−1})."""
        tau = np.asarray(tau, dtype=float)
        fed_back = self._state[..., tde.STATE.tau, :]
        if tau.shape != fed_back.shape or not np.all(np.isfinite(tau)):
            raise LawError(f'applied torque must be finite with shape {fed_back.shape}, '
                           f'got {tau!r}')
        fed_back[...] = tau

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """The last sample's τ, ε, σ, S and Ĥ (copies); NaN where a law has none."""
        return {name: self._out[..., getattr(tde.OUT, name), :].copy() for name in SIGNALS}


@numba.njit(cache=True)
def _best_delay(sent, effort, mismatch, memory, delay):
    """TdeLaw._estimate_delay's sums (in place) and the lag they choose (compiled: it runs
    at every sample)."""
    for lag in range(sent.shape[0]):
        total = 0.0
        for j in range(effort.size):
            if math.isfinite(effort[j]):
                total += abs(sent[lag, j] - effort[j])
        mismatch[lag] = mismatch[lag] * memory + total
    best = 0
    for lag in range(1, mismatch.size):
        if mismatch[lag] < mismatch[best]:
            best = lag
    if best != delay and mismatch[best] < 0.5 * mismatch[delay]:
        return best
    return delay


def make_law(settings: LawSettings | dict | None = None, n_joints: int = 3,
             batch: int | None = None, inertia_model=None, **overrides) -> TdeLaw:
    """Build a law from settings (a LawSettings, a dict, or the defaults) plus overrides."""
    if settings is None:
        settings = LawSettings()
    elif isinstance(settings, dict):
        settings = LawSettings.from_dict(settings)
    if overrides:
        settings = settings.replace(**overrides)
    return TdeLaw(settings, n_joints, batch, inertia_model)


def warm_up(n_joints: int = 3, laws=LAWS) -> None:
    """Compile (or load from numba's cache) every law's single-arm kernel now, not at the
    first real sample (nor at a change of law at run time)."""
    zeros = np.zeros(n_joints)
    for name in laws:
        make_law(n_joints=n_joints, law=name).update(0.0, zeros + 0.1, zeros, zeros, zeros,
                                                     zeros)
