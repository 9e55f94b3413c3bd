"""The controller core's settings: run-time changes, the report, the checks.

:class:`CoreSettings` is a part of :class:`~anat_control.control.core.ControllerCore` (its
base class), kept apart because it only reads and replaces what the loop uses: the law
settings, the trajectory settings, the options and the reference generator.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields

import numpy as np

from ..laws import LAW_PARAMETERS, LawSettings
from ..reference import make_reference
from ..reference.trajectory import TrajectorySettings
from .answers import _json_ready
from .options import DEFAULT_MAX_STATE_AGE_S, GENERATED


class CoreSettings:
    """Settings of :class:`~anat_control.control.core.ControllerCore` (see there)."""

    # --- settings --------------------------------------------------------------------------
    def configure(self, law_settings: LawSettings | Mapping | None = None,
                  trajectory_settings: TrajectorySettings | None = None,
                  **option_changes) -> dict:
        """Change settings at run time; everything is validated before anything changes.

        A change of law (``law``) restarts it at the next state (bumpless: τ_init from the
        measured effort, else the last torque sent); gains take effect at the next state.
        ``option_changes``: options by name, those of
        :data:`~anat_control.control.options.CHANGEABLE_OPTIONS` (the others are refused).

        Returns
        -------
        dict
            :meth:`settings`, as now in effect.

        Raises
        ------
        ValueError
            Naming what is wrong; nothing changed then.
        """
        law = self._law_settings if law_settings is None else \
            self._checked_law_settings(law_settings)
        trajectory = self._trajectory_settings if trajectory_settings is None else \
            self._checked_trajectory_settings(trajectory_settings)
        options = self._options.changed(option_changes)
        if law.law != self._law_settings.law:
            self._law_fresh = True
        if self._supervisor_stop is not None:  # new settings: the user has seen the stop
            self._supervisor_stop = None
            self._law_fresh = True
        self._law.configure(law)
        self._law_settings = law
        if self._follower is not None:
            self._follower.configure(trajectory)
        self._trajectory_settings = trajectory
        self._options = options
        self._sync_stamp_clock()
        return self.settings()

    def settings(self) -> dict:
        """The effective settings as JSON-ready values (inf as null), for the settings topic.

        ``law`` is every law setting with per-joint ones as one value per joint
        (``LawSettings.from_dict`` reads it back); ``reference`` the mode and its parameters;
        ``trajectory`` the limits and tolerances (used in ``trajectory`` mode); the timeouts and
        the joints.
        """
        n = self.n_joints
        law = {}
        for param in LAW_PARAMETERS:
            value = getattr(self._law_settings, param.name)
            if param.type == 'per_joint':
                value = np.broadcast_to(np.asarray(value, dtype=float), (n,))
            law[param.name] = value
        trajectory = {f.name: getattr(self._trajectory_settings, f.name)
                      for f in fields(self._trajectory_settings) if f.name != 'joints'}
        return _json_ready({
            'joints': list(self.joints),
            'law': law,
            'reference': {'mode': self.mode, **self._reference_settings},
            'time_origin': (('first state; after a stop the measured pose is held'
                             if self.resume_after_stop == 'hold' else
                             'first state; goes on across restarts unless the stamps go back')
                            if self.mode in GENERATED else 'every start of the law'),
            'resume_after_stop': self.resume_after_stop,
            'trajectory': trajectory,
            **self._options.to_dict(),
            'supervisor': self.supervisor_report(),
            # where M̄(q) of m_bar_source model comes from (None: no model given)
            'inertia_model': getattr(self._law.inertia_model, 'source',
                                     None if self._law.inertia_model is None else 'given'),
        })

    def supervisor_report(self) -> dict | None:
        """The supervisor's M̄ in effect, its measured TDE gains, its changes and a stop
        (None without a supervisor)."""
        supervisor = self._law.supervisor
        if supervisor is None:
            return None
        return _json_ready({
            'm_bar': supervisor.m_bar, 'scale': supervisor.scale,
            'measured_tde_gain': supervisor.measured_gain,
            'events': [event.to_dict(self.joints) for event in supervisor.events],
            'stop': self._supervisor_stop})

    # --- checks ----------------------------------------------------------------------------
    def _checked_law_settings(self, settings, inertia_model=None) -> LawSettings:
        if isinstance(settings, Mapping):
            settings = LawSettings.from_dict(dict(settings))
        if not isinstance(settings, LawSettings):
            raise ValueError(f'law settings must be a LawSettings or a mapping, got {settings!r}')
        settings.arrays(self.n_joints)  # every field, for this many joints (names the field)
        law = getattr(self, '_law', None)
        if settings.m_bar_source == 'model' and inertia_model is None and \
                (law is None or law.inertia_model is None):
            raise ValueError("m_bar_source model needs the arm's model: the controller has "
                             "none (parameters 'model_file', 'robot_description')")
        return settings

    def _checked_trajectory_settings(self, settings) -> TrajectorySettings:
        if not isinstance(settings, TrajectorySettings):
            raise ValueError(f'trajectory settings must be a TrajectorySettings, got {settings!r}')
        if tuple(settings.joints) != self.joints:
            raise ValueError(f'trajectory settings are for joints {list(settings.joints)}, the '
                             f'controller controls {list(self.joints)}')
        return settings

    def _sync_stamp_clock(self) -> None:
        """A stamp going back and older than the age limit is a clock step (a reordered state
        that old would be refused anyway); without a limit, the estimator's default."""
        self._stamp_clock.step_s = self.max_state_age_s or DEFAULT_MAX_STATE_AGE_S

    def _make_generator(self, mode, settings) -> tuple[object | None, dict]:
        """The generator of a generated mode (a reference kind) and its effective parameters
        (for settings())."""
        if mode not in GENERATED:
            if settings:
                raise ValueError(f'reference_settings are for the generated modes '
                                 f'{list(GENERATED)}, not {mode!r}')
            return None, {}
        generator = make_reference(mode, **dict(settings or {}))
        if generator.n_joints != self.n_joints:
            raise ValueError(f'the {mode} reference has {generator.n_joints} joints, the '
                             f'controller {self.n_joints} ({list(self.joints)})')
        effective = {}
        for f in fields(generator):
            value = getattr(generator, f.name)
            if value is None:  # the sinusoid's offset: zeros
                value = np.zeros(self.n_joints)
            effective[f.name] = (np.broadcast_to(np.asarray(value, dtype=float),
                                                 (self.n_joints,))
                                 if np.ndim(value) else float(value))
        return generator, effective
