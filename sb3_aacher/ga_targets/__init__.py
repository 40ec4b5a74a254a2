"""The RL fitnesses that ``ga-tune`` optimises: ``ddpg_her`` (GA+DDPG+HER), ``aacher`` and ``sb3``.

Each module defines a :class:`ga_tune.targets.base.TargetSpec` called ``TARGET``, registered under the
``ga_tune.targets`` entry-point group in pyproject.toml, as ``limo_py.ga_target`` is: ``ga_tune`` finds them by name
and never imports ``sb3_aacher`` itself. Each trains through :func:`sb3_aacher.experiment.run_experiment`.
"""
