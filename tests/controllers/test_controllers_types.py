"""The records' hand-written ``__init__``s (``controllers.types``) against the ones ``dataclass`` writes."""

from __future__ import annotations

import copy
import dataclasses
import inspect
import pickle

import pytest

from controllers.types import Command, PlanarState, Reference


def _dataclass_twin(cls):
    """A twin of ``cls`` with the ``__init__`` that ``dataclass(frozen=True, slots=True)`` writes."""
    fields = [(f.name, f.type, dataclasses.field(default=f.default)) if f.default is not dataclasses.MISSING
              else (f.name, f.type) for f in dataclasses.fields(cls)]
    return dataclasses.make_dataclass(cls.__name__, fields, frozen=True, slots=True)


@pytest.mark.parametrize("cls", [PlanarState, Reference, Command])
def test_same_signature_as_the_dataclass_init(cls):
    twin = _dataclass_twin(cls)
    def params(c):
        return [(p.name, p.kind, p.default) for p in inspect.signature(c.__init__).parameters.values()]

    assert params(cls) == params(twin)
    assert cls.__slots__ == twin.__slots__


@pytest.mark.parametrize("cls, args, kwargs", [
    (PlanarState, (1.0, -2.0, 3.5, 0.0, 0.1, -0.2), {}),
    (Reference, (1.0, 2.0), {}),
    (Reference, (1.0, 2.0, 3.0), {"z3dot_d": 4.0}),
    (Reference, (), {"x_d": 1, "z_d": 2}),
    (Command, (10.0, 0.5), {}),
    (Command, (10.0, 0.5, 0.1, -0.3), {}),
])
def test_same_record_as_the_dataclass_init(cls, args, kwargs):
    twin = _dataclass_twin(cls)
    obj, ref = cls(*args, **kwargs), twin(*args, **kwargs)
    assert dataclasses.astuple(obj) == dataclasses.astuple(ref)
    assert repr(obj).split("(", 1)[1] == repr(ref).split("(", 1)[1]
    assert obj == cls(*args, **kwargs) and hash(obj) == hash(cls(*args, **kwargs))
    assert pickle.loads(pickle.dumps(obj)) == obj == copy.deepcopy(obj)
    assert dataclasses.replace(obj) == obj
    with pytest.raises(dataclasses.FrozenInstanceError):
        obj.__setattr__(dataclasses.fields(cls)[0].name, 0.0)


def test_missing_or_unknown_arguments_are_type_errors():
    with pytest.raises(TypeError):
        PlanarState(1.0, 2.0)
    with pytest.raises(TypeError):
        Reference(1.0, 2.0, w=3.0)
    with pytest.raises(TypeError):
        Command()
