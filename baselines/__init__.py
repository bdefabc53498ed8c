"""The DICArt paper's baselines as apeloop estimator plugins: each a package of its own that uses
only apeloop's public estimator API (:mod:`harness.contract`) and reaches apeloop through the
``apeloop.estimators`` and ``apeloop.commands`` entry points, as a third party's would."""
