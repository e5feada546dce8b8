"""Robustness sweeps: seeded, randomised studies of many closed-loop runs on Ray.

Public API: :class:`~sims.sweep.spec.SweepSpec`, :func:`~sims.sweep.spec.load_spec`,
:class:`~sims.sweep.spec.SweepSpecError`, :func:`~sims.sweep.spec.scenario_for`,
:func:`~sims.sweep.execute.run_sweep`, :class:`~sims.sweep.execute.RowStore`,
:class:`~sims.sweep.execute.SweepError`, :func:`~sims.sweep.report.summarize`,
:func:`~sims.sweep.report.plot`. Ray and pyarrow (the ``scale`` extra) are imported only when a
sweep runs.
"""
