import pytest

from harness.estimator import ESTIMATORS, make_estimator
from harness.registry import Registry, RegistryError, parse_spec


def test_spec_parsing() -> None:
    assert parse_spec("noisy-oracle:trans_m=0.05,rot_deg=3,seed=2") == (
        "noisy-oracle",
        {"trans_m": 0.05, "rot_deg": 3, "seed": 2},
    )
    assert parse_spec("dicart:coupling=off,reverse=flow,x=true") == (
        "dicart",
        {"coupling": "off", "reverse": "flow", "x": True},
    )
    for bad in ("", ":a=1", "oracle:a", "oracle:a=1,a=2", "oracle:=3"):
        with pytest.raises(RegistryError, match="malformed spec"):
            parse_spec(bad)


def test_unknown_names_suggest_the_closest() -> None:
    with pytest.raises(RegistryError, match=r"did you mean 'oracle'\?.*dummy"):
        make_estimator("orcale")
    with pytest.raises(RegistryError, match="rejects options"):
        make_estimator("oracle:rot_deg=3")
    with pytest.raises(RegistryError, match="already registered"):
        ESTIMATORS.register("oracle", "x:y")


def test_lazy_import_errors_are_clear() -> None:
    reg: Registry[object] = Registry("thing")
    reg.register("broken", "no_such_module_here:Thing")
    with pytest.raises(RegistryError, match="cannot import"):
        reg.get("broken")
