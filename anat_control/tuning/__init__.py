"""Tuning and robustness: how M̄ and the gains are chosen for an arm, and how far they hold.

* :mod:`.rule`: the paper's rule for M̄ (Section 4.2) from an arm's mass matrix, and the
  sampled TDE band (re-exported here);
* :mod:`.delay_band`: the band when the torque acts d samples late (docs/delay.md);
* :mod:`.engine`: the engine that runs batches of closed-loop runs (this process, a local
  or a real Dask cluster);
* :mod:`.search`, :mod:`.report`: the seeded gain search of ``tune`` and its report
  (docs/tuning.md);
* :mod:`.robustness`, :mod:`.matrix`: the robustness maps and matrix (docs/robustness.md).
"""
from .rule import (
    LOW_END_MARGIN,
    QUANTILES,
    RuleResult,
    admissible_joint_range,
    admissible_scale,
    diagonal_m_bar,
    evaluate_rule,
    mass_matrices,
    ntsosm_pd_gains,
    practical_tde_band,
    rule_norms,
    sample_configurations,
    sampling_box,
    scale_range,
    stable_tde_gains,
    tde_gain_bounds,
    tde_gains,
    tde_loop_matrix,
    tde_loop_radius,
)

__all__ = ['LOW_END_MARGIN', 'QUANTILES', 'RuleResult', 'admissible_joint_range',
           'admissible_scale', 'diagonal_m_bar', 'evaluate_rule', 'mass_matrices',
           'ntsosm_pd_gains',
           'practical_tde_band', 'rule_norms', 'sample_configurations', 'sampling_box',
           'scale_range', 'stable_tde_gains', 'tde_gain_bounds', 'tde_gains',
           'tde_loop_matrix', 'tde_loop_radius']
