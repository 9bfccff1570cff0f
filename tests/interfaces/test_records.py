"""``interfaces.records.one_call_init``: the same record as the dataclass's own ``__init__`` builds, in one call."""

import copy
import dataclasses
import inspect
import pickle
from dataclasses import InitVar, dataclass, field

import pytest

from interfaces.records import one_call_init


def _declare(decorate):
    @decorate
    @dataclass(frozen=True)
    class Record:
        a: int
        b: float = 2.0
        c: list = field(default_factory=list)
        d: int = field(default=7, init=False)
        n: tuple = field(default_factory=lambda: (1,), init=False)
        e: str = field(default="k", kw_only=True)

        def __post_init__(self):
            object.__setattr__(self, "b", float(self.b))

    return Record


Fast, Plain = _declare(one_call_init), _declare(lambda cls: cls)
Fast.__qualname__, Plain.__qualname__ = "Fast", "Plain"  # module-level names, so that pickle finds them


@pytest.mark.parametrize(("args", "kwargs"), [((1,), {}), ((1, 3), {"e": "z"}), ((1, 3, [1]), {}), ((), {"a": 4})])
def test_builds_what_the_dataclass_builds(args, kwargs):
    fast, plain = Fast(*args, **kwargs), Plain(*args, **kwargs)
    assert list(vars(fast).items()) == list(vars(plain).items())  # same fields, same order, post-init applied
    assert dataclasses.asdict(fast) == dataclasses.asdict(plain)
    assert repr(fast).removeprefix("Fast") == repr(plain).removeprefix("Plain")
    assert fast == Fast(*args, **kwargs) and hash(Fast(1, 2.0, ())) == hash(Fast(1, 2.0, ()))
    assert pickle.loads(pickle.dumps(fast)) == fast and copy.deepcopy(fast) == fast
    assert dataclasses.replace(fast, a=5) == Fast(5, fast.b, fast.c, e=fast.e)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.a = 3


def test_same_signature_and_argument_errors():
    fast, plain = (inspect.signature(cls.__init__).parameters.values() for cls in (Fast, Plain))
    assert [(p.name, p.kind, p.annotation) for p in fast] == [(p.name, p.kind, p.annotation) for p in plain]
    assert [p.default for p in fast][:3] == [p.default for p in plain][:3]  # c's factory: a sentinel in both
    assert Fast(1).c is not Fast(1).c  # a fresh default from the factory each time
    for bad_args, bad_kwargs in [((), {}), ((1, 2, 3, 4), {}), ((1,), {"nope": 1})]:
        with pytest.raises(TypeError):
            Fast(*bad_args, **bad_kwargs)


def test_refuses_what_it_cannot_build():
    with pytest.raises(TypeError, match="frozen"):
        one_call_init(dataclass(type("Mutable", (), {"__annotations__": {"a": int}})))
    with pytest.raises(TypeError, match="slots"):
        one_call_init(dataclass(frozen=True, slots=True)(type("Slotted", (), {"__annotations__": {"a": int}})))

    @dataclass(frozen=True)
    class WithInitVar:
        a: int
        scale: InitVar[int] = 0

        def __post_init__(self, scale):
            pass

    with pytest.raises(TypeError, match="InitVar"):
        one_call_init(WithInitVar)


def test_from_fields_is_the_record_its_init_would_build():
    from dataclasses import FrozenInstanceError, dataclass

    from interfaces.records import from_fields

    @dataclass(frozen=True)
    class Rec:
        a: float
        b: tuple

    values = {"a": 1.5, "b": (1, 2)}
    rec = from_fields(Rec, values)
    assert rec == Rec(1.5, (1, 2)) and hash(rec) == hash(Rec(1.5, (1, 2))) and rec.__dict__ is values
    with pytest.raises(FrozenInstanceError):
        rec.a = 2.0
