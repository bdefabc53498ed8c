"""The estimator's own process: the framed wire protocol and the server an isolated estimator
runs in (:mod:`harness.remote.server`, ``python -m harness.remote.server``).

A layer beside the orchestration, not inside it: it imports only :mod:`harness.contract` (and
numpy), so the server process starts without the harness's evaluation machinery. The harness's
side of the protocol is :class:`harness.eval.isolation.IsolatedEstimator`.
"""
