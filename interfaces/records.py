"""``one_call_init``: a frozen dataclass whose ``__init__`` stores all its fields in one call (``from_fields``: one
built from a dict of them).

The loop builds a dozen small frozen records every tick (the state estimate, the setpoint, the failsafe and
flight-state inputs, the ticker's tick, the link's attitude record, the pose sample). The
``__init__`` that ``dataclass(frozen=True)`` writes stores each field with ``object.__setattr__``, one C call per
field, and on the project's shared 2-core VM such a call costs ~1-2 us against ~0.06 us for a plain attribute store:
a 19-field ``FlightInputs`` took ~30 us to build. Decorated with ``one_call_init``, the class keeps everything the
dataclass generated (frozen ``__setattr__``/``__delattr__``, ``__eq__``, ``__hash__``, ``__repr__``, ``fields``,
``asdict``, ``replace``, pickling, ``__post_init__``) and only its ``__init__`` is replaced by one with the same
signature and defaults that sets the instance's ``__dict__`` in a single ``object.__setattr__``. The class must be a
frozen dataclass *without* ``slots`` (a slotted instance has no ``__dict__`` to set)::

    @one_call_init
    @dataclass(frozen=True)
    class Tick:
        ...
"""

from __future__ import annotations

import dataclasses
import inspect

__all__ = ["from_fields", "one_call_init"]

_set = object.__setattr__


def from_fields(cls: type, values: dict):
    """An instance of frozen dataclass ``cls`` (no slots) whose ``__dict__`` is ``values``, taken as it is: neither
    ``__init__`` nor ``__post_init__`` runs, so the caller guarantees that ``values`` holds exactly the fields, each
    already what the validating ``__init__`` would store. ``one_call_init``'s one call, for records built from a
    dict on the loop's hot path."""
    obj = object.__new__(cls)
    _set(obj, "__dict__", values)
    return obj


def one_call_init(cls: type) -> type:
    """Replace the ``__init__`` of frozen dataclass ``cls`` (no slots, no ``InitVar``) by a one-call one."""
    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen:
        raise TypeError(f"{cls.__name__}: one_call_init needs a frozen dataclass")
    if "__slots__" in cls.__dict__:
        raise TypeError(f"{cls.__name__}: one_call_init needs a dataclass without slots (it sets __dict__)")
    init_names = [f.name for f in dataclasses.fields(cls) if f.init]
    if list(inspect.signature(cls.__init__).parameters)[1:] != init_names:  # InitVar arguments are not fields
        raise TypeError(f"{cls.__name__}: one_call_init does not support InitVar fields")
    namespace: dict = {"_set": _set, "_MISSING": dataclasses.MISSING}
    positional, keyword, items = [], [], []
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            namespace[f"_d_{f.name}"] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            namespace[f"_f_{f.name}"] = f.default_factory
        if not f.init:
            if f.default_factory is dataclasses.MISSING:
                continue  # as in the dataclass's own __init__: the class attribute is the default
            value = f"_f_{f.name}()"
        elif f.default_factory is not dataclasses.MISSING and f.default is dataclasses.MISSING:
            value = f"_f_{f.name}() if {f.name} is _MISSING else {f.name}"
        else:
            value = f.name
        items.append(f"{f.name!r}: {value}")
        if f.init:
            default = ("" if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
                       else f"=_d_{f.name}" if f.default is not dataclasses.MISSING else "=_MISSING")
            (keyword if f.kw_only else positional).append(f"{f.name}{default}")
    args = ", ".join(["self", *positional, *(["*", *keyword] if keyword else [])])
    body = f"    _set(self, '__dict__', {{{', '.join(items)}}})\n"
    if hasattr(cls, "__post_init__"):
        body += "    self.__post_init__()\n"
    # exec, as dataclasses itself writes __init__: the field names are the arguments, defaults come by name
    exec(f"def __init__({args}):\n{body}", namespace)  # noqa: S102 - source built from the class's own fields
    init = namespace["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__module__ = cls.__module__
    init.__doc__ = cls.__init__.__doc__
    init.__annotations__ = dict(cls.__init__.__annotations__)
    cls.__init__ = init
    return cls
