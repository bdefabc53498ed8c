"""The factory as the runner meets it, without a simulator or an estimator's process: the task
environment is made with the run's settings and the policy's controller, a task's own input
checks run, an estimator is isolated with the run's limits (apeloop's oracles excepted), and what
cannot be built is refused with a message naming the spec."""

from __future__ import annotations

from typing import Any, ClassVar

import pytest

from harness.contract import Estimator, RegistryError
from harness.contract.registry import ESTIMATORS, POLICIES
from harness.estimators.dummy import DummyEstimator
from harness.estimators.oracle import OracleEstimator
from harness.eval import factory
from harness.eval.config import EvalConfig
from harness.eval.isolation import remote_error

pytestmark = pytest.mark.unit


def _made_with(monkeypatch: pytest.MonkeyPatch, config: EvalConfig) -> tuple[list[str], dict[str, Any]]:
    """What make_task_env asked of the registry and of Gymnasium."""
    import gymnasium

    looked_up: list[str] = []
    made: dict[str, Any] = {}
    monkeypatch.setattr(factory, "task_class", lambda task: looked_up.append(task))
    monkeypatch.setattr(gymnasium, "make", lambda *args, **kwargs: made.update(args=args, kwargs=kwargs) or "env")
    assert factory.make_task_env(config) == "env"
    return looked_up, made


def test_the_task_environment_gets_the_runs_settings_and_the_policys_controller(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    controller = POLICIES.get("grasp-pull").control_mode
    looked_up, made = _made_with(
        monkeypatch, EvalConfig("OpenLaptop-v2", "oracle", split="val", depth_noise="realistic")
    )
    assert looked_up == ["OpenLaptop-v2"]  # importing the task's class registers it with Gymnasium
    assert made == {
        "args": ("OpenLaptop-v2",),
        "kwargs": {"obs_mode": "none", "control_mode": controller, "split": "val", "depth_noise": "realistic"},
    }
    # the objects and the camera only when the run names them (a plugin task need not know them)
    _, made = _made_with(monkeypatch, EvalConfig("OpenLaptop-v2", "oracle", asset="/objects", viewpoint="wide"))
    assert made["kwargs"]["asset"].endswith("objects") and made["kwargs"]["viewpoint"] == "wide"
    assert {"split", "depth_noise", "obs_mode", "control_mode", "asset", "viewpoint"} == set(made["kwargs"])


class _Checked:
    calls: ClassVar[list[tuple[str, Any]]] = []

    @classmethod
    def check_inputs(cls, split: str, depth_noise: str) -> None:
        cls.calls.append(("inputs", (split, depth_noise)))

    @classmethod
    def check_asset(cls, path: str) -> None:
        cls.calls.append(("asset", path))


def test_a_tasks_own_input_checks_run_before_the_run_and_a_plugin_may_have_none(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    _Checked.calls = []
    monkeypatch.setattr(factory, "task_class", lambda task: _Checked)
    factory.check_task_inputs(EvalConfig("OpenLaptop-v2", "oracle", split="val", depth_noise="realistic"))
    assert _Checked.calls == [("inputs", ("val", "realistic"))]
    factory.check_task_inputs(EvalConfig("OpenLaptop-v2", "oracle", asset="/objects"))
    assert _Checked.calls[1][0] == "inputs" and _Checked.calls[2][0] == "asset"

    class Plugin:  # no check_inputs: nothing to run, and no error
        check_asset = _Checked.check_asset

    monkeypatch.setattr(factory, "task_class", lambda task: Plugin)
    factory.check_task_inputs(EvalConfig("OpenLaptop-v2", "oracle"))
    assert len(_Checked.calls) == 3


def test_what_builds_no_estimator_or_policy_is_refused_naming_the_spec_and_what_it_built(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(factory, "_build", lambda registry, spec: 42)
    with pytest.raises(RegistryError, match=r"^estimator 'odd:x=1' built a int, not an Estimator$"):
        factory.make_estimator("odd:x=1")
    with pytest.raises(RegistryError, match=r"^policy 'odd' built a int, not a Policy$"):
        factory.make_policy("odd")


def test_a_constructor_that_rejects_its_options_is_named_with_them() -> None:
    class Picky(Estimator):
        def __init__(self, **options: Any) -> None:
            raise TypeError("no, thank you")

        def estimate(self, obs: Any) -> Any: ...

    class Registry:
        kind = "estimator"

        def get(self, name: str) -> type:
            return Picky

    with pytest.raises(RegistryError, match=r"^estimator 'picky' rejects options \{'k': 1\}: no, thank you$"):
        factory._build(Registry(), "picky:k=1")

    class Strict(Estimator):
        def __init__(self, scale: float = 1.0) -> None: ...

        def estimate(self, obs: Any) -> Any: ...

    Registry.get = lambda self, name: Strict  # type: ignore[method-assign]
    with pytest.raises(RegistryError, match=r"^estimator 'strict' has no option 'k'"):
        factory._build(Registry(), "strict:k=1")  # the kind is named in the option check too


class _Isolated:
    """Stands in for IsolatedEstimator: records how it was asked to start."""

    made: ClassVar[list[dict[str, Any]]] = []
    raises: Exception | None = None

    def __init__(self, path: str, options: dict[str, Any], **kwargs: Any) -> None:
        if _Isolated.raises is not None:
            raise _Isolated.raises
        _Isolated.made.append({"path": path, "options": options, **kwargs})


@pytest.fixture
def isolated(monkeypatch: pytest.MonkeyPatch) -> type[_Isolated]:
    _Isolated.made, _Isolated.raises = [], None
    monkeypatch.setattr(factory, "IsolatedEstimator", _Isolated)
    return _Isolated


def test_an_estimator_is_isolated_with_the_runs_limits(isolated: type[_Isolated]) -> None:
    est = factory.open_estimator("dummy:seed=3", timeout=5.0, python="/opt/py/bin/python", threads=1)
    assert isinstance(est, _Isolated)
    (made,) = isolated.made
    assert made == {
        "path": "harness.estimators.dummy:DummyEstimator",
        "options": {"seed": 3},
        "timeout": 5.0,
        "python": "/opt/py/bin/python",
        "threads": 1,
        "name": "dummy",
    }
    factory.open_estimator("dummy")
    assert isolated.made[1]["timeout"] == 60.0 and isolated.made[1]["python"] is None
    assert isolated.made[1]["threads"] is None


def test_privilege_follows_the_class_whether_registered_by_path_or_by_class(
    monkeypatch: pytest.MonkeyPatch, isolated: type[_Isolated]
) -> None:
    for target in ("harness.estimators.oracle:OracleEstimator", OracleEstimator):
        monkeypatch.setattr(ESTIMATORS, "target", lambda name, t=target: t)
        assert type(factory.open_estimator("oracle")) is OracleEstimator  # in this process
    assert isolated.made == []
    monkeypatch.setattr(ESTIMATORS, "target", lambda name: "somewhere.else:Thing")
    factory.open_estimator("thing")
    assert isolated.made[-1]["path"] == "somewhere.else:Thing"  # a path is imported in its own process
    monkeypatch.setattr(ESTIMATORS, "target", lambda name: DummyEstimator)
    factory.open_estimator("dummy")
    assert isolated.made[-1]["path"] == "harness.estimators.dummy:DummyEstimator"
    monkeypatch.setattr(ESTIMATORS, "target", lambda name: len)
    with pytest.raises(RegistryError, match=r"^estimator 'fn' names a builtin_function_or_method, not an Estimator"):
        factory.open_estimator("fn")
    monkeypatch.setattr(ESTIMATORS, "target", lambda name: int)
    with pytest.raises(RegistryError, match="names a type, not an Estimator class"):
        factory.open_estimator("int")


def test_errors_from_the_estimators_process_read_as_option_errors_or_as_they_are(
    isolated: type[_Isolated],
) -> None:
    isolated.raises = remote_error("TypeError", "__init__() got an unexpected keyword 'k'")
    with pytest.raises(RegistryError, match=r"^estimator 'dummy' rejects options \{'k': 1\}: "):
        factory.open_estimator("dummy:k=1")
    isolated.raises = remote_error("RegistryError", "estimator 'dummy' has no option 'k'")
    with pytest.raises(RegistryError, match=r"^estimator 'dummy' has no option 'k'$"):
        factory.open_estimator("dummy:k=1")
    isolated.raises = remote_error("ValueError", "weights are broken")
    with pytest.raises(Exception, match="weights are broken") as info:
        factory.open_estimator("dummy")
    assert not isinstance(info.value, RegistryError)


def test_a_class_that_does_not_import_back_is_found_through_its_entry_point(
    monkeypatch: pytest.MonkeyPatch, isolated: type[_Isolated]
) -> None:
    class Moved(DummyEstimator):
        pass

    Moved.__module__ = "nowhere.at.all"

    class EntryPoint:
        def __init__(self, value: str, loaded: Any) -> None:
            self.value, self.loaded = value, loaded

        def load(self) -> Any:
            if isinstance(self.loaded, Exception):
                raise self.loaded
            return self.loaded

    asked: list[dict[str, Any]] = []

    def entry_points(**kwargs: Any) -> list[EntryPoint]:
        asked.append(kwargs)
        return [EntryPoint("broken:X", ImportError("broken")), EntryPoint("other:Y", DummyEstimator),
                EntryPoint("plugin.mod:Moved", Moved)]  # fmt: skip

    monkeypatch.setattr(factory.metadata, "entry_points", entry_points)
    assert factory._import_path("moved", Moved) == "plugin.mod:Moved"
    assert asked == [{"group": ESTIMATORS.group, "name": "moved"}]
    monkeypatch.setattr(ESTIMATORS, "target", lambda name: Moved)
    factory.open_estimator("moved")  # the estimator's process imports it by its entry point's value
    assert isolated.made[-1]["path"] == "plugin.mod:Moved" and asked[-1]["name"] == "moved"
    monkeypatch.setattr(factory.metadata, "entry_points", lambda **kwargs: [])
    with pytest.raises(RegistryError, match=r"^estimator 'moved': nowhere.at.all:.*Moved does not import as"):
        factory._import_path("moved", Moved)
