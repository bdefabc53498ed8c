"""apeloop's harness, in layers that only import downwards:

- :mod:`harness.contract`: the data contract every package speaks (types, categories, the
  estimator and policy protocols, registries); numpy and scipy only.
- :mod:`harness.remote`: the estimator's own process (the wire protocol and the server an
  isolated estimator runs in); the contract only, so that process starts light.
- :mod:`harness.metrics`: pose errors and statistics, pure functions.
- :mod:`harness.eval`: the orchestration layer: configuration, episodes, workers, records and
  runs; it finds tasks, policies and estimators by name through the registries.
- :mod:`harness.analysis`: reports, paired comparisons, the regression gate, tolerance sweeps.
- :mod:`harness.cli`: the ``apeloop`` command line, a thin host over the layers above and the
  commands other packages register.
"""
