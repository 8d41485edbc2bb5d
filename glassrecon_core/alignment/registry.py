"""The alignment methods, registered: one :class:`MethodSpec` per method.

Everything that names or runs a method reads it from here: :func:`~.dispatch.align` and
:func:`~.request.align_request` dispatch through :attr:`MethodSpec.fit`, the request checks
its options with :attr:`MethodSpec.options` (a frozen dataclass whose fields carry their
bounds: :func:`option_field`), :attr:`MethodSpec.limits` and :attr:`MethodSpec.cost`, the CLI
builds its ``--method`` choices, the web app its request models, ``/api/meta`` its method
list and the pages their pickers from :func:`methods`.

The built-in methods register themselves in their own modules (``global`` in
:mod:`.global_fit`, ``local`` in :mod:`.local`, ``robust`` in :mod:`.robust`, ``none`` in
:mod:`.metric`, ``planes`` in :mod:`.planes`), imported by the package in that order. A new
method is one module with one :func:`register_method` call (docs/design.md, "Adding an
alignment method"); packages may also register through the ``glassrecon.methods`` entry
point group (each entry point names a module, or a callable run once, that registers).
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable, Collection, Iterator, Sequence
from collections.abc import Set as AbstractSet
from dataclasses import MISSING, Field, dataclass, field, fields
from typing import TYPE_CHECKING, Any, Literal, TypeAlias, TypeVar

import numpy as np
import numpy.typing as npt

from glassrecon_core.errors import AlignmentError, GlassReconError

if TYPE_CHECKING:
    from glassrecon_core.camera import Intrinsics

    from .common import Alignment, Space

__all__ = [
    "ENTRY_POINT_GROUP",
    "MASK_MARK",
    "MASK_METHODS",
    "MASK_NOTE",
    "METHODS",
    "NO_FIT_STATEMENT",
    "NO_FIT_WORDING",
    "AlignRequestError",
    "BuiltinMethod",
    "DEFAULT_METHOD",
    "FitCall",
    "MaskWording",
    "Method",
    "MethodSpec",
    "OptionValue",
    "default_methods",
    "get_method",
    "load_entry_points",
    "mask_methods",
    "mask_statement",
    "method_label",
    "method_names",
    "methods",
    "option_bounds",
    "option_field",
    "register_method",
    "per_registry",
    "registry_version",
    "unregister_method",
    "uses_glass_mask",
]

#: A method's name: a registered one (:func:`method_names`; checked where a name comes in:
#: :func:`get_method`, :class:`~.request.AlignRequest`). ``str``, not a Literal: the set of
#: methods is the registry's, open to new ones.
Method: TypeAlias = str
#: The built-in methods' names, for readers and type checkers only: NOT the source of truth
#: (that is the registry; ``tests/core/test_method_registry.py`` checks the built-ins
#: registered are exactly these, in this order). A request takes any registered name.
BuiltinMethod: TypeAlias = Literal["global", "local", "robust", "none", "planes"]
#: The method used when none is named (an :class:`~.request.AlignRequest`, ``align`` and
#: ``correct`` on the command line, ``GET /api/meta`` ``default_method`` for the pages).
DEFAULT_METHOD: BuiltinMethod = "robust"
#: A method option's value (as :class:`~.request.AlignRequest` holds it).
OptionValue: TypeAlias = int | float | str | bool | None
#: Entry point group whose entries register methods (:func:`load_entry_points`).
ENTRY_POINT_GROUP = "glassrecon.methods"
#: The mask statement of a method that fits nothing (``none``: the metric prior as is).
NO_FIT_STATEMENT = "no fit (the metric prior as is): the glass mask takes no part"


class AlignRequestError(GlassReconError):
    """An alignment request is invalid; ``field`` names the offending field."""

    def __init__(self, field_name: str, message: str) -> None:
        super().__init__(f"{field_name}: {message}")
        self.field = field_name
        self.message = message


# ----------------------------------------------------------------------------- options


def option_field(default: Any, *, minimum: float | None = None, maximum: float | None = None,
                 exclusive_minimum: bool = False, enum: Sequence[str] | None = None,
                 description: str = "") -> Any:
    """A field of a method's options dataclass with its bounds and a one-line description:
    ``rows: int = option_field(4, minimum=1, description="grid rows")``. The request
    refuses values outside [minimum, maximum] (``exclusive_minimum``: above minimum) and
    words not in ``enum``, naming ``options.NAME``; ``/api/meta`` and the API schema say
    them. Defaults without this: integers >= 0, numbers >= 0, any word."""
    meta = {"minimum": minimum, "maximum": maximum, "exclusive_minimum": exclusive_minimum,
            "enum": tuple(enum) if enum is not None else None, "description": description}
    return field(default=default, metadata={"glassrecon": meta})


def option_bounds(f: Field[Any]) -> dict[str, Any]:
    """The bounds of options field ``f`` (:func:`option_field`; empty values when not given)."""
    empty = {"minimum": None, "maximum": None, "exclusive_minimum": False, "enum": None,
             "description": ""}
    return {**empty, **f.metadata.get("glassrecon", {})}


# ----------------------------------------------------------------------------- fit call


@dataclass(frozen=True)
class FitCall:
    """What a method's fit gets (:attr:`MethodSpec.fit`), checked by the dispatch.

    prior: (H, W) float prior in ``space`` units; raw_m: (H, W) float sensor depth, meters,
    0 / NaN = no reading (both numeric 2-D arrays of one shape). space: the fitting space.
    seed: random draws. options: an instance of :attr:`MethodSpec.options` (None when the
    method takes none). mask: (H, W) glass mask to leave out of the fit (None: blind);
    valid: optional (H, W) bool further restricting the fit pixels. glass_mask: (H, W)
    instance ids of the sample (0 = not glass), for methods that always use the mask
    (:attr:`MethodSpec.needs_mask`); intrinsics: the camera, for
    :attr:`MethodSpec.needs_intrinsics`. draws: precomputed draws (``local``'s test hook,
    :attr:`MethodSpec.takes_draws`). t_start: ``time.perf_counter()`` at the call (for
    ``diagnostics.seconds``)."""

    prior: npt.NDArray[Any]
    raw_m: npt.NDArray[Any]
    space: Space
    seed: int = 0
    options: Any = None
    mask: npt.NDArray[Any] | None = None
    valid: npt.NDArray[np.bool_] | None = None
    glass_mask: npt.NDArray[Any] | None = None
    intrinsics: Intrinsics | None = None
    draws: Any = None
    t_start: float = 0.0


@dataclass(frozen=True)
class MaskWording:
    """How a method that always uses the glass mask says so (:func:`mask_statement`):
    ``blind``, ``used`` and ``ignored`` describe what the request's ``use_mask`` did (the
    fit left the glass out, or was given the mask but ignored it)."""

    blind: str
    used: str
    ignored: str


#: The wording of every other method (the paper's: the mask takes part only when asked).
_PLAIN = MaskWording(blind="glass mask not used (blind, as published)",
                     used="glass mask used (glass pixels left out of the fit)",
                     ignored="glass mask given but not used (too few valid pixels outside it)")
#: The wording of a method that fits nothing (``none``).
NO_FIT_WORDING = MaskWording(NO_FIT_STATEMENT, NO_FIT_STATEMENT, NO_FIT_STATEMENT)


@dataclass(frozen=True)
class MethodSpec:
    """One alignment method.

    name: what requests, URLs, the CLI and tables call it (letters, digits, ``_``, ``-``).
    fit: ``fit(call: FitCall) -> Alignment`` (depth (H, W) float32 meters, 0 = invalid);
    AlignmentError when it cannot align. options: the frozen dataclass of its options
    (None: it takes none); its fields' defaults are the method's, their bounds
    :func:`option_field`; its ``__post_init__`` may raise AlignmentError ``"align: NAME
    ..."`` (the request names ``options.NAME``). limits: optional ``limits(options,
    given)`` raising :class:`AlignRequestError` for bounds between options (``given``:
    the names the request set, to name one of them). cost: optional ``cost(options,
    n_pixels)`` in work units (about 1 ns of CPU each; None: the worst over image sizes),
    bounded per request by :data:`~.request.MAX_WORK`; None: one pass over the pixels,
    counted as 0. needs_mask: always uses the glass mask (marked † in tables; the fit gets
    ``call.glass_mask``); needs_intrinsics: needs the camera (``call.intrinsics``).
    description: one line for people; label: the name in pickers and tables (default:
    name). default: in the default method set (the compare page, ``eval``, benchmarks);
    metric_only: only for a prior marked metric (``none``). mask_wording: how it states its
    mask use (:func:`mask_statement`; default: the paper's, or :data:`NO_FIT_WORDING`
    when it fits nothing). takes_draws: accepts precomputed draws (``local``). fits: False
    for a method that fits nothing (``none``): it is never given the glass mask."""

    name: str
    fit: Callable[[FitCall], Alignment]
    options: type[Any] | None = None
    needs_mask: bool = False
    needs_intrinsics: bool = False
    cost: Callable[[Any, int | None], float] | None = None
    limits: Callable[[Any, Collection[str]], None] | None = None
    description: str = ""
    label: str = ""
    default: bool = False
    metric_only: bool = False
    mask_wording: MaskWording | None = None
    takes_draws: bool = False
    fits: bool = True

    def __post_init__(self) -> None:
        name = self.name
        if not (isinstance(name, str) and name and len(name) <= 32
                and all(c.isascii() and (c.isalnum() or c in "_-") for c in name)):
            raise GlassReconError(f"method name must be 1-32 letters, digits, '_' or '-', got {name!r}")
        if self.options is not None:
            for f in fields(self.options):
                if f.default is MISSING:
                    raise GlassReconError(f"method {name!r}: option {f.name!r} needs a default")

    @property
    def title(self) -> str:
        """The label, or the name."""
        return self.label or self.name

    def option_names(self) -> tuple[str, ...]:
        """Its options (sorted; ``use_mask`` is the request's own field, never an option)."""
        if self.options is None:
            return ()
        return tuple(sorted(f.name for f in fields(self.options) if f.name != "use_mask"))

    def wording(self) -> MaskWording:
        """How it states its mask use."""
        if self.mask_wording is not None:
            return self.mask_wording
        return _PLAIN if self.fits else NO_FIT_WORDING


# ----------------------------------------------------------------------------- registry

_LOCK = threading.RLock()
_SPECS: dict[str, MethodSpec] = {}
_VERSION = [0]
_PLUGINS: list[bool] = []  # [True] once the entry points are loaded


def _specs() -> dict[str, MethodSpec]:
    """The registry, with the ``glassrecon.methods`` entry points loaded on first use (so a
    worker process started afresh knows the same plugin methods as the server)."""
    if not _PLUGINS:
        with _LOCK:
            if not _PLUGINS:
                _PLUGINS.append(True)
                load_entry_points()
    return _SPECS


def register_method(spec: MethodSpec, *, replace: bool = False) -> MethodSpec:
    """Add ``spec`` (after the methods registered before it); a name taken already is
    refused unless ``replace``. Returns ``spec``."""
    if not isinstance(spec, MethodSpec):
        raise GlassReconError(f"register_method takes a MethodSpec, got {type(spec).__name__}")
    with _LOCK:
        if spec.name in _SPECS and not replace:
            raise GlassReconError(f"method {spec.name!r} is registered already")
        _SPECS[spec.name] = spec
        _VERSION[0] += 1
    return spec


def unregister_method(name: str) -> None:
    """Remove method ``name`` (tests, plugins); a name not registered is ignored."""
    with _LOCK:
        if _SPECS.pop(name, None) is not None:
            _VERSION[0] += 1


def registry_version() -> int:
    """A number that changes whenever a method is registered or removed (caches of what is
    derived from the registry, such as the web app's request models, key on it)."""
    return _VERSION[0]


_T = TypeVar("_T")


def per_registry(build: Callable[[], _T]) -> Callable[[], _T]:
    """``build`` wrapped to run once per state of the registry (:func:`registry_version`):
    what is derived from the method set (the web app's request models and routers) is built
    again only after a method is registered or removed."""
    cached = functools.cache(lambda _version: build())

    @functools.wraps(build)
    def current() -> _T:
        return cached(registry_version())

    return current


def methods() -> tuple[MethodSpec, ...]:
    """Every registered method, in registration order."""
    return tuple(_specs().values())


def method_names() -> tuple[str, ...]:
    """The registered method names, in registration order."""
    return tuple(_specs())


def default_methods(*, metric: bool = False) -> tuple[str, ...]:
    """The default method set (:attr:`MethodSpec.default`), plus the metric-only methods
    (``none``) for a metric prior."""
    return tuple(s.name for s in _specs().values() if s.default or (metric and s.metric_only))


def get_method(name: str) -> MethodSpec:
    """The method named ``name``; AlignmentError ``"align: unknown method ..."`` naming
    the registered ones."""
    spec = _specs().get(name) if isinstance(name, str) else None
    if spec is None:
        raise AlignmentError(f"align: unknown method {name!r}; choose one of {', '.join(_SPECS)}")
    return spec


class _Names(Sequence[str]):
    """The registered names, read when used (``m in METHODS``, ``choices=METHODS``)."""

    def __getitem__(self, i: Any) -> Any:
        return method_names()[i]

    def __len__(self) -> int:
        return len(_specs())

    def __iter__(self) -> Iterator[str]:
        return iter(method_names())

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in _specs()

    def __eq__(self, other: object) -> bool:
        return tuple(self) == (tuple(other) if isinstance(other, Sequence) else other)

    def __hash__(self) -> int:
        return hash(method_names())

    def __repr__(self) -> str:
        return repr(method_names())


#: The registered method names: a live, read-only view of the registry (equal to
#: :func:`method_names`; a method registered later is in it).
METHODS: Sequence[str] = _Names()


def mask_methods() -> frozenset[str]:
    """The methods that always use the glass mask (:attr:`MethodSpec.needs_mask`)."""
    return frozenset(s.name for s in _specs().values() if s.needs_mask)


class _MaskNames(AbstractSet[str]):
    """The registered methods that always use the glass mask, read when used."""

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and uses_glass_mask(name)

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(mask_methods()))

    def __len__(self) -> int:
        return len(mask_methods())

    def __repr__(self) -> str:
        return repr(set(self))


#: Methods that use the glass mask whatever the request says (the paper's methods do not):
#: a live view of :func:`mask_methods`. Tables mark them with :data:`MASK_MARK`.
MASK_METHODS: AbstractSet[str] = _MaskNames()
#: The mark tables put after such a method's name, and the note that explains it.
MASK_MARK = "†"
MASK_NOTE = f"{MASK_MARK} uses the glass mask (the paper's methods do not)"


def method_label(method: str) -> str:
    """``method``, marked with :data:`MASK_MARK` when it uses the glass mask."""
    return f"{method} {MASK_MARK}" if uses_glass_mask(method) else method


def uses_glass_mask(method: str) -> bool:
    """True for a registered method that always uses the glass mask (``planes``)."""
    spec = _specs().get(method)
    return spec is not None and spec.needs_mask


def mask_statement(use_mask: bool, used: bool | None = None, *, method: str | None = None) -> str:
    """How the glass mask took part: requested (``use_mask``) and, when known, whether
    the aligner used it (``used``: robust ignores a mask that leaves too few pixels), in
    the words of ``method`` (:attr:`MethodSpec.mask_wording`; ``planes``: its pane planes
    use the mask, ``use_mask`` / ``used`` describe its robust fit; ``none`` fits nothing:
    :data:`NO_FIT_STATEMENT`)."""
    spec = _specs().get(method) if method is not None else None
    w = spec.wording() if spec is not None else _PLAIN
    if not use_mask:
        return w.blind
    return w.ignored if used is False else w.used


def load_entry_points() -> tuple[str, ...]:
    """Import the ``glassrecon.methods`` entry points (each registers its methods when
    loaded; a callable is called once). Returns the names of the entry points loaded. The
    registry does it once by itself, when it is first read."""
    from importlib.metadata import entry_points

    done = []
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        obj = ep.load()
        if callable(obj) and not isinstance(obj, type):
            obj()
        done.append(ep.name)
    return tuple(done)
