"""One parameter table per namespace: what every declaration, check and document reads.

A :class:`Param` is one parameter as the nodes declare it (name, type, default, unit,
description, inclusive range, read-only, and for arrays the length rule); a :class:`Spec` is
the ordered table of one namespace (``robot.*``, ``actuation.*``, a node's own parameters).
The ROS nodes declare from it (:func:`cdsm_ros.ros.parameters.declare_spec`), their
``--help`` tables and the README's parameter tables are rendered from it, and the libraries
take their defaults and ranges from it. The pattern of ros2_control's
generate_parameter_library, without the code generator. No rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import numbers
from typing import Any, Callable, cast, Dict, Iterable, Iterator, List, Mapping, Optional
from typing import Sequence, Tuple, Type

#: Element types by name: a parameter's ``type`` is one of these, or one followed by ``[]``.
TYPES = {'bool': bool, 'int': int, 'float': float, 'str': str}

#: Length rules of the arrays (documentation, and what the library checks look for).
PER_MOTOR = 'one per motor'
PER_CABLE = 'one per cable'
PER_SECTION = 'one per section'
THREE_PER_SECTION = 'three per section'


def _is(value: Any, kind: type) -> bool:
    """Tell whether ``value`` has the element type ``kind`` as rcl types it (a bool no int)."""
    if kind is bool:
        return isinstance(value, bool)
    if kind is int:
        return isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if kind is float:
        return isinstance(value, float)
    return isinstance(value, str)


@dataclass(frozen=True)
class Param:
    """One parameter: everything its declaration, its checks and its documentation need.

    Attributes
    ----------
    name : str
        Full (dotted) name, e.g. ``'actuation.control_rate'``.
    type : str
        ``'bool'``, ``'int'``, ``'float'``, ``'str'``, or one of them followed by ``'[]'``
        (an array). The default must be of exactly this type (``100.0`` for a float), as a
        ROS parameter's type is its default's.
    default : bool, int, float, str or tuple of one of them
        Default value (arrays as tuples: the table is immutable; :attr:`value` is a list).
    description : str
        What it is, without the unit (:attr:`text` adds it).
    unit : str
        SI unit (``'m'``, ``'rad'``, ``'s'``, ``'Hz'``, ...); empty for none.
    minimum, maximum : int or float, optional
        Inclusive range; for an array, of each element. rcl enforces it on scalars.
    read_only : bool
        True where a change needs a restart. A node may declare it otherwise where it
        handles a change itself (its declaration says so).
    length : str
        For an array, how many elements it has (:data:`PER_MOTOR`, ...); empty: any.
    """

    name: str
    type: str       # noqa: A003 - the word of ROS descriptors and parameter libraries
    default: Any
    description: str
    unit: str = ''
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    read_only: bool = False
    length: str = ''

    def __post_init__(self) -> None:
        elem = TYPES.get(self.type[:-2] if self.is_array else self.type)
        if elem is None:
            raise ValueError(f'parameter {self.name}: unknown type {self.type!r}')
        values = self.default if self.is_array else (self.default,)
        if self.is_array and (not isinstance(values, tuple) or not values):
            raise ValueError(f'parameter {self.name}: an array default is a non-empty tuple '
                             '(ROS cannot type an empty list)')
        bad = [v for v in values if not _is(v, elem)]
        if bad:
            raise ValueError(f'parameter {self.name}: default {self.default!r} is not of type '
                             f'{self.type}')
        if (self.minimum is not None or self.maximum is not None) and elem in (bool, str):
            raise ValueError(f'parameter {self.name}: a range needs a numeric type')
        if not self.in_range(self.default):
            raise ValueError(f'parameter {self.name}: default {self.default!r} is outside '
                             f'its range {self.range_text()}')
        if self.length and not self.is_array:
            raise ValueError(f'parameter {self.name}: a length rule needs an array')

    @property
    def is_array(self) -> bool:
        """True for an array parameter (``type`` ends with ``[]``)."""
        return self.type.endswith('[]')

    @property
    def element_type(self) -> Type[Any]:
        """Python type of the value (of each element for an array)."""
        return TYPES[self.type[:-2] if self.is_array else self.type]

    @property
    def value(self) -> Any:
        """The default as a parameter value: a new list for an array."""
        return list(self.default) if self.is_array else self.default

    @property
    def text(self) -> str:
        """The descriptor's description: the description with its unit, ``'... [m]'``."""
        return f'{self.description} [{self.unit}]' if self.unit else self.description

    @property
    def has_range(self) -> bool:
        """True if a minimum or a maximum is set."""
        return self.minimum is not None or self.maximum is not None

    def in_range(self, value: Any) -> bool:
        """Tell whether ``value`` (each element of an array) is finite and in the range.

        Values without a range, and non-numeric values, are in range: the type is checked
        elsewhere (rcl for the nodes, the library's own checks).
        """
        if not self.has_range:
            return True
        values = value if isinstance(value, (list, tuple)) else (value,)
        lo, hi = self.bounds()
        for v in values:
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                continue
            x = cast(float, v)          # an int stays one: 2 ** 63 - 1 is no float
            if not (math.isfinite(x) and lo <= x <= hi):
                return False
        return True

    def bounds(self) -> Tuple[float, float]:
        """Return ``(minimum, maximum)``, ``-inf``/``inf`` for a missing end."""
        return (-math.inf if self.minimum is None else self.minimum,
                math.inf if self.maximum is None else self.maximum)

    def range_text(self) -> str:
        """Return the range as ``[lo, hi]`` (``-inf``/``inf`` for a missing end), or ''."""
        if not self.has_range:
            return ''
        lo = '-inf' if self.minimum is None else bound_text(self.minimum)
        hi = 'inf' if self.maximum is None else bound_text(self.maximum)
        return f'[{lo}, {hi}]'


def bound_text(value: float) -> str:
    """Write a range end as the ``--help`` tables do (``:g`` for floats, ints in full)."""
    return f'{value:g}' if isinstance(value, float) else str(value)


class Spec(Mapping[str, Param]):
    """The ordered parameter table of one namespace, keyed by full name.

    Parameters
    ----------
    name : str
        Name of the table (``'actuation'``, ``'trial_runner'``): its README heading.
    prefix : str
        What every name starts with (``'actuation.'``); empty for a node's own parameters.
    params : sequence of Param
        The entries, in declaration order.
    notes : str
        One or two sentences for the README above the table (markdown).
    """

    def __init__(self, name: str, prefix: str, params: Sequence[Param], notes: str = ''):
        self.name = name
        self.prefix = prefix
        self.notes = notes
        self._params: Dict[str, Param] = {}
        for p in params:
            if not p.name.startswith(prefix) or p.name == prefix:
                raise ValueError(f'spec {name}: {p.name!r} does not start with {prefix!r}')
            if p.name in self._params:
                raise ValueError(f'spec {name}: {p.name!r} is there twice')
            self._params[p.name] = p

    def __getitem__(self, name: str) -> Param:
        return self._params[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._params)

    def __len__(self) -> int:
        return len(self._params)

    def __repr__(self) -> str:
        return f'Spec({self.name!r}, {len(self)} parameters)'

    # One table is one object: compared and hashed by identity, not as a dict.
    __eq__ = object.__eq__
    __hash__ = object.__hash__

    def full(self, name: str) -> str:
        """Full name of ``name``, given with or without the prefix (KeyError if unknown)."""
        full = name if name in self._params else self.prefix + name
        if full not in self._params:
            raise KeyError(f'{name!r} is not a parameter of {self.name}')
        return full

    def local(self, name: str) -> str:
        """``name`` without the prefix (``'actuation.bitrate'`` -> ``'bitrate'``)."""
        return self.full(name)[len(self.prefix):]

    def select(self, names: Optional[Iterable[str]] = None) -> List[Param]:
        """Return the entries named (full or local names, in that order); all by default."""
        return list(self.values()) if names is None else [self[self.full(n)] for n in names]

    def defaults(self, local: bool = False) -> Dict[str, Any]:
        """Return the default of every entry (new lists for arrays), by full or local name."""
        return {(self.local(n) if local else n): p.value for n, p in self.items()}

    def local_names(self, where: Callable[[Param], bool] = lambda p: True) -> Tuple[str, ...]:
        """Local names of the entries for which ``where(param)`` is true, in order."""
        return tuple(self.local(n) for n, p in self.items() if where(p))
