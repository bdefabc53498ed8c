"""Spec strings and the generic registry: typed option values, malformed specs, lazy imports,
entry points and their collisions, did-you-mean."""

from __future__ import annotations

import dataclasses
import math
from importlib import metadata
from typing import Any

import pytest

from harness.contract import registry as registry_module
from harness.contract.registry import CATEGORIES, ESTIMATORS, TASKS, Registry, RegistryError, parse_spec, parse_value
from harness.eval.factory import make_estimator

pytestmark = pytest.mark.unit


# --- values and specs ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, expected",
    [
        ("3", 3),
        ("-2", -2),
        ("0", 0),
        ("0.5", 0.5),
        ("3.0", 3.0),
        ("1e3", 1000.0),
        ("-0.25", -0.25),
        ("true", True),
        ("True", True),
        ("TRUE", True),
        ("false", False),
        ("FALSE", False),
        ("False", False),
        ("off", "off"),
        ("flow", "flow"),
        ("yes", "yes"),
        ("drawer.pt", "drawer.pt"),
        ("", ""),
    ],
)
def test_parse_value_types(text: str, expected: Any) -> None:
    got = parse_value(text)
    assert got == expected
    assert type(got) is type(expected), f"{text!r} -> {got!r} ({type(got).__name__})"


def test_parse_value_special_floats() -> None:
    assert parse_value("inf") == math.inf and math.isnan(parse_value("nan"))


def test_spec_parsing() -> None:
    assert parse_spec("noisy-oracle:trans_m=0.05,rot_deg=3,seed=2") == (
        "noisy-oracle",
        {"trans_m": 0.05, "rot_deg": 3, "seed": 2},
    )
    name, options = parse_spec("x:n=3,x=0.5,a=True,b=FALSE,c=true,s=hello")
    assert name == "x" and options == {"n": 3, "x": 0.5, "a": True, "b": False, "c": True, "s": "hello"}
    assert type(options["n"]) is int and type(options["x"]) is float
    assert all(type(options[k]) is bool for k in "abc") and type(options["s"]) is str
    assert parse_spec("dicart:coupling=off,reverse=flow,x=true") == (
        "dicart",
        {"coupling": "off", "reverse": "flow", "x": True},
    )


def test_spec_without_options_and_whitespace() -> None:
    assert parse_spec("oracle") == ("oracle", {})
    assert parse_spec("oracle:") == ("oracle", {})
    assert parse_spec("oracle:  ") == ("oracle", {})
    assert parse_spec("  oracle  ") == ("oracle", {})
    assert parse_spec(" noisy : trans_m = 0.05 , seed = 2 ") == ("noisy", {"trans_m": 0.05, "seed": 2})


def test_spec_splits_at_the_first_colon_and_the_first_equals() -> None:
    assert parse_spec("x:path=c:/data/a.pt") == ("x", {"path": "c:/data/a.pt"})
    assert parse_spec("x:expr=a=b") == ("x", {"expr": "a=b"})
    assert parse_spec("x:empty=") == ("x", {"empty": ""})


@pytest.mark.parametrize(
    "bad",
    [
        "",
        " ",
        ":a=1",
        "oracle:a",
        "oracle:a=1,a=2",
        "oracle:=3",
        "oracle: =3",
        "oracle:a=1,",
        "oracle:,a=1",
        "oracle:a=1,,b=2",
    ],
)
def test_malformed_specs_raise(bad: str) -> None:
    with pytest.raises(RegistryError, match="malformed spec"):
        parse_spec(bad)


def test_malformed_spec_messages_say_what_is_wrong() -> None:
    with pytest.raises(RegistryError, match=r"expected NAME\[:key=value,\.\.\.\]"):
        parse_spec(":a=1")
    with pytest.raises(RegistryError, match="'a' is not key=value"):
        parse_spec("oracle:a")
    with pytest.raises(RegistryError, match="'a' given twice"):
        parse_spec("oracle:a=1, a =2")
    assert issubclass(RegistryError, ValueError)


# --- the registry -----------------------------------------------------------------------------


class _EP:
    """A stand-in for an importlib entry point (name and value are all the registry reads)."""

    def __init__(self, name: str, value: str) -> None:
        self.name, self.value = name, value


def _fake_entry_points(monkeypatch: pytest.MonkeyPatch, groups: dict[str, list[_EP]]) -> list[str]:
    calls: list[str] = []

    def entry_points(*, group: str) -> list[_EP]:
        calls.append(group)
        return groups.get(group, [])

    monkeypatch.setattr(registry_module.metadata, "entry_points", entry_points)
    return calls


def test_register_get_and_names() -> None:
    reg: Registry[Any] = Registry("thing")
    obj = object()
    reg.register("b", obj)
    reg.register("a", "math:sqrt")
    assert reg.names() == ["a", "b"]
    assert "a" in reg and "b" in reg and "c" not in reg
    assert reg.get("b") is obj
    assert reg.get("a") is math.sqrt
    reg.unregister("a")
    reg.unregister("never-registered")
    assert reg.names() == ["b"]


def test_string_targets_import_lazily_and_once(monkeypatch: pytest.MonkeyPatch) -> None:
    reg: Registry[Any] = Registry("thing")
    reg.register("broken", "no_such_module_here:Thing")  # nothing is imported yet
    reg.register("sqrt", "math:sqrt")
    with pytest.raises(RegistryError, match=r"thing 'broken': cannot import 'no_such_module_here:Thing'"):
        reg.get("broken")
    reg.register("missing-attr", "math:no_such_function")
    with pytest.raises(RegistryError, match="cannot import 'math:no_such_function'"):
        reg.get("missing-attr")
    assert reg.get("sqrt") is math.sqrt
    # imported once: the object replaces the string
    imported: list[str] = []
    monkeypatch.setattr(registry_module.importlib, "import_module", lambda m: imported.append(m))
    assert reg.get("sqrt") is math.sqrt and imported == []


def test_registering_twice_is_an_error() -> None:
    reg: Registry[Any] = Registry("widget")
    reg.register("a", 1)
    with pytest.raises(RegistryError, match="widget 'a' is already registered"):
        reg.register("a", 2)
    assert reg.get("a") == 1


def test_registered_context_manager_removes_the_entry_even_on_error() -> None:
    reg: Registry[Any] = Registry("thing")
    with reg.registered("tmp", 42):
        assert reg.get("tmp") == 42
    assert "tmp" not in reg
    with pytest.raises(KeyError), reg.registered("tmp", 43):
        assert reg.get("tmp") == 43
        raise KeyError("boom")
    assert "tmp" not in reg
    reg.register("kept", 1)
    with pytest.raises(RegistryError, match="already registered"), reg.registered("kept", 2):
        pass
    assert reg.get("kept") == 1  # a refused registration does not unregister the old entry


def test_unknown_names_suggest_the_closest() -> None:
    reg: Registry[Any] = Registry("estimator")
    for name in ("oracle", "noisy-oracle", "dummy"):
        reg.register(name, name)
    with pytest.raises(
        RegistryError,
        match=r"unknown estimator 'orcale'; did you mean 'oracle'\? Choose one of \['dummy', 'noisy-oracle', 'oracle'\]",
    ):
        reg.get("orcale")
    with pytest.raises(RegistryError) as info:
        reg.get("zzzzzz")
    assert str(info.value) == "unknown estimator 'zzzzzz' Choose one of ['dummy', 'noisy-oracle', 'oracle']"


def test_entry_points_fill_the_registry_once(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = _fake_entry_points(monkeypatch, {"g.things": [_EP("sqrt", "math:sqrt"), _EP("floor", "math:floor")]})
    reg: Registry[Any] = Registry("thing", "g.things")
    assert calls == []  # nothing is read before the registry is used
    assert reg.names() == ["floor", "sqrt"]
    assert reg.get("sqrt") is math.sqrt and "floor" in reg
    reg.register("extra", 1)
    assert calls == ["g.things"]
    # an explicit registration may not shadow an entry point
    with pytest.raises(RegistryError, match="already registered"):
        reg.register("sqrt", "math:ceil")


def test_each_use_loads_the_entry_points_first(monkeypatch: pytest.MonkeyPatch) -> None:
    for use in (lambda r: r.names(), lambda r: "sqrt" in r, lambda r: r.get("sqrt")):
        _fake_entry_points(monkeypatch, {"g": [_EP("sqrt", "math:sqrt")]})
        reg: Registry[Any] = Registry("thing", "g")
        use(reg)
        assert reg.names() == ["sqrt"]
    _fake_entry_points(monkeypatch, {"g": [_EP("sqrt", "math:sqrt")]})
    reg = Registry("thing", "g")
    assert "sqrt" in reg
    reg = Registry("thing", "g")
    assert reg.get("sqrt") is math.sqrt
    reg = Registry("thing", "g")
    with pytest.raises(RegistryError, match="already registered"):
        reg.register("sqrt", "x:y")


def test_a_registry_without_a_group_reads_no_entry_points(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = _fake_entry_points(monkeypatch, {})
    reg: Registry[Any] = Registry("thing")
    assert reg.names() == [] and calls == []


def test_two_packages_claiming_one_name_is_an_error(monkeypatch: pytest.MonkeyPatch) -> None:
    _fake_entry_points(
        monkeypatch,
        {
            "g": [
                _EP("twice", "pkg_a.mod:Thing"),
                _EP("twice", "pkg_b.mod:Thing"),
                _EP("same", "math:sqrt"),
                _EP("same", "math:sqrt"),  # one package seen twice (e.g. two install paths): fine
                _EP("thrice", "a:X"),
                _EP("thrice", "b:X"),
                _EP("thrice", "c:X"),
            ]
        },
    )
    reg: Registry[Any] = Registry("estimator", "g")
    with pytest.raises(
        RegistryError,
        match=r"estimator 'twice' is registered by several packages: \['pkg_a.mod:Thing', 'pkg_b.mod:Thing'\]",
    ):
        reg.get("twice")
    with pytest.raises(RegistryError, match=r"\['a:X', 'b:X', 'c:X'\]"):
        reg.get("thrice")
    assert reg.get("same") is math.sqrt


def test_the_project_registries_come_from_its_entry_points() -> None:
    assert {"oracle", "noisy-oracle", "dummy", "dicart"} <= set(ESTIMATORS.names())
    assert {"OpenDrawer-v2", "OpenLaptop-v2"} <= set(TASKS.names())
    from tasks.kits import DRAWER, LAPTOP

    assert CATEGORIES.get("drawer") is DRAWER and CATEGORIES.get("laptop") is LAPTOP
    declared = {ep.name for ep in metadata.entry_points(group="apeloop.estimators")}
    assert declared <= set(ESTIMATORS.names())


def test_estimator_specs_through_the_factory() -> None:
    with pytest.raises(RegistryError, match=r"did you mean 'oracle'\?.*dummy"):
        make_estimator("orcale")
    with pytest.raises(RegistryError, match="'oracle' has no option 'rot_deg'; it takes no options"):
        make_estimator("oracle:rot_deg=3")
    with pytest.raises(
        RegistryError, match=r"no option 'trans' \(did you mean 'trans_m'\?\); its options: rot_deg, trans_m"
    ):
        make_estimator("noisy-oracle:trans=0.02")
    with pytest.raises(RegistryError, match="option 'seed' must be an integer, got 'x'"):
        make_estimator("noisy-oracle:seed=x")
    with pytest.raises(RegistryError, match=r"option 'seed' must be an integer, got 1\.5"):
        make_estimator("noisy-oracle:seed=1.5")
    with pytest.raises(RegistryError, match=r"must be a number, got '0.1:seed=2' \(options are separated by commas"):
        make_estimator("noisy-oracle:trans_m=0.1:seed=2")
    assert make_estimator("noisy-oracle:trans_m=1").trans_m == 1  # an integer is a number
    with pytest.raises(RegistryError, match="already registered"):
        ESTIMATORS.register("oracle", "x:y")
    with pytest.raises(RegistryError, match="malformed spec"):
        make_estimator("noisy-oracle:trans_m")


class _Opts:
    def __init__(self, mode: str = "on", path: str | None = None, n: int = 1, anything: object = None) -> None:
        pass


def test_options_parsed_as_numbers_or_flags_stay_text_where_text_is_asked_for() -> None:
    from harness.contract.registry import check_options

    got = check_options("estimator", "x", _Opts, {"mode": True, "path": 123, "n": 2, "anything": 1.5})
    assert got == {"mode": "true", "path": "123", "n": 2, "anything": 1.5}  # the class judges "true"
    with pytest.raises(RegistryError, match="option 'n' must be an integer, got 'two'"):
        check_options("estimator", "x", _Opts, {"n": "two"})


def test_keyword_options_are_checked_against_the_dataclass_a_class_names() -> None:
    from harness.contract.registry import check_options

    @dataclasses.dataclass
    class Fields:
        reach: float = 0.2
        careful: bool = True

    class Kw:
        option_fields = Fields

        def __init__(self, **overrides: object) -> None:
            pass

    assert check_options("policy", "kw", Kw, {"reach": 1}) == {"reach": 1}
    with pytest.raises(
        RegistryError, match=r"'kw' has no option 'rech' \(did you mean 'reach'\?\); its options: reach, careful"
    ):
        check_options("policy", "kw", Kw, {"rech": 0.3})
    with pytest.raises(RegistryError, match="option 'careful' must be true or false, got 'maybe'"):
        check_options("policy", "kw", Kw, {"careful": "maybe"})

    class Free:
        def __init__(self, **anything: object) -> None:
            pass

    assert check_options("policy", "free", Free, {"x": 1}) == {"x": 1}  # nothing to check against


class _Typed:
    def __init__(self, flag: bool = False, n: int = 1, path: str | None = None) -> None:
        pass


def test_option_types_are_exact_and_messages_say_what_was_wanted() -> None:
    """A flag takes true or false and a count takes an integer, never each other (True is an int
    to Python); ``None | str`` asks for text as ``str | None`` does; a wrong type's message names
    the option and, only where the value holds a colon, hints at commas."""
    from harness.contract.registry import check_options

    assert check_options("estimator", "t", _Typed, {"flag": True, "n": 3, "path": 7}) == {
        "flag": True,
        "n": 3,
        "path": "7",
    }
    with pytest.raises(RegistryError, match=r"^estimator 't': option 'n' must be an integer, got True$"):
        check_options("estimator", "t", _Typed, {"n": True})
    with pytest.raises(RegistryError, match=r"^estimator 't': option 'flag' must be true or false, got 1$"):
        check_options("estimator", "t", _Typed, {"flag": 1})
    with pytest.raises(
        RegistryError,
        match=r"^estimator 't': option 'n' must be an integer, got '2:x' "
        r"\(options are separated by commas: NAME:key=value,key=value\)$",
    ):
        check_options("estimator", "t", _Typed, {"n": "2:x"})
