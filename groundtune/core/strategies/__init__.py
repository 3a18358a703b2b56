"""Tuning strategies, one module each, behind a small registry (:mod:`.registry`).

=================  ==========================================  ===========================
name               what it flies                               config type
=================  ==========================================  ===========================
``paper``          the paper's procedure: one-at-a-time         :class:`.configs.PaperConfig`
                   perturbations, Gauss-Newton, threshold stop
``statistical``    the same procedure, stopping when the        :class:`.configs.StatisticalConfig`
                   +-``band_sigma`` band is inside the threshold
``model_based``    one gain-parameterised LOES fitted to all    :class:`.configs.ModelBasedConfig`
                   maneuvers, simultaneous perturbations
=================  ==========================================  ===========================

A strategy is a pure function ``decide(config, state) -> Decision`` of the
:class:`~groundtune.core.tuner_config.TunerConfig` (the problem: gains, bounds, targets, plus
the strategy's own config in ``config.strategy``) and the history
(:class:`~groundtune.core.tuner_types.TunerState`). This package's ``__init__`` imports nothing,
so that :mod:`.configs` can be imported by :mod:`groundtune.core.tuner_config` without a cycle.
"""
