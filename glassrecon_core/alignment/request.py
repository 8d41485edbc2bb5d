"""One alignment request: which method aligns a prior, in which space, with which seed,
whether the glass mask is given, and the method's options.

Every consumer takes an :class:`AlignRequest` and nothing else: ``glassrecon eval`` and
``glassrecon correct``, the compare page and ``POST /api/samples/{stem}/align``, the 3D
view and its deep links, and the benchmark jobs. :func:`align_request` is the one place
where a request becomes an :func:`~glassrecon_core.alignment.align` call, so the same request
gives the same numbers everywhere (a view that showed ``global`` with the glass mask
next to one without it would disagree by a factor of four on a large see-through pane).

Forms (all canonical, so equal requests give equal text and equal keys):

- :meth:`AlignRequest.to_dict` / :meth:`AlignRequest.from_dict`: ``{"method", "space",
  "seed", "use_mask", "options"}`` (options sorted by name); :meth:`AlignRequest.to_json`
  is that dict as compact JSON with sorted keys; :attr:`AlignRequest.key` hashes it (for
  caches).
- :meth:`AlignRequest.to_query` / :meth:`AlignRequest.from_query`: URL query pairs
  ``method=global&space=auto&seed=0&use_mask=false&opt.iterations=200`` (links between
  views; the 3D view also takes this text as one path segment, its characters are all
  safe in a path).

Validation raises :class:`AlignRequestError` (a GlassReconError) naming the field
(``method``, ``space``, ``seed``, ``use_mask``, ``options.NAME``). The methods and their
options are the registry's (:mod:`.registry`): a method's options are the fields of its
:attr:`~.registry.MethodSpec.options` class (``local``:
:class:`~glassrecon_core.alignment.LocalOptions`, ``robust``:
:class:`~glassrecon_core.alignment.RobustOptions`, ``planes``:
:class:`~glassrecon_core.alignment.PlanesOptions`, robust's plus ``min_confidence``)
except ``use_mask`` (the request's own field decides whether a mask is given); ``global``
and ``none`` take none. Each field's range is its :func:`~.registry.option_field`
bounds, the bounds between options the spec's ``limits`` and the work the spec's
``cost`` (at most :data:`MAX_WORK` per request).

A method that ALWAYS uses the glass mask (``planes``, ``needs_mask``: it replaces the
depth inside each confident pane by the pane's suggested plane,
:func:`~glassrecon_core.alignment.planes.align_planes`) gets the mask whatever
``use_mask`` says; its ``use_mask`` says only whether its robust fit leaves the glass
pixels out, as for ``robust``; :func:`mask_statement` says both (``method="planes"``).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import MISSING, dataclass, field, fields, replace
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from glassrecon_core.camera import Intrinsics
from glassrecon_core.errors import AlignmentError

from .common import Alignment, Space
from .cost import (
    MAX_DRAWN_PIXELS,
    MAX_OPTION_INT,
    MAX_PATCHES,
    MAX_REFINE_LOOPS,
    MAX_SCREENED,
    MAX_WORK,
    local_work,
    robust_work,
)
from .dispatch import run_method
from .registry import (
    DEFAULT_METHOD,
    METHODS,
    NO_FIT_STATEMENT,
    AlignRequestError,
    Method,
    MethodSpec,
    OptionValue,
    get_method,
    mask_statement,
    option_bounds,
)

__all__ = [
    "MAX_DRAWN_PIXELS",
    "MAX_OPTION_INT",
    "MAX_PATCHES",
    "MAX_REFINE_LOOPS",
    "MAX_SCREENED",
    "MAX_SEED",
    "MAX_WORK",
    "NO_FIT_STATEMENT",
    "OPTION_PREFIX",
    "SPACE_CHOICES",
    "WORK_MODELS",
    "AlignRequest",
    "AlignRequestError",
    "OptionValue",
    "SpaceChoice",
    "align_request",
    "describe_methods",
    "local_work",
    "mask_statement",
    "option_names",
    "option_schema",
    "options_json_schema",
    "parse_option",
    "request_work",
    "requests_for",
    "robust_work",
    "work_bound_text",
]

SpaceChoice = Literal["auto", "depth", "disparity"]
SPACE_CHOICES: tuple[str, ...] = ("auto", "depth", "disparity")
#: Largest seed (seeds are 0 .. 2**31 - 1, what every consumer can store).
MAX_SEED = 2**31 - 1
#: Query-parameter prefix of an option: ``opt.iterations=200``.
OPTION_PREFIX = "opt."
_REQUEST_KEYS = ("method", "space", "seed", "use_mask", "options")
#: Option fields that belong to the request itself (RobustOptions.use_mask).
_RESERVED = {"use_mask": "use_mask is a field of the request, not an option"}
#: Text option values: words that need no escaping anywhere in a URL.
_TEXT = re.compile(r"[A-Za-z0-9_.-]{1,64}")
_TRUE = ("true", "1", "yes", "on")
_FALSE = ("false", "0", "no", "off")


def _spec(method: str) -> MethodSpec | None:
    """The registered method ``method`` (None when it is not one)."""
    try:
        return get_method(method)
    except AlignmentError:
        return None


def _options_class(method: str) -> type[Any] | None:
    spec = _spec(method)
    return spec.options if spec is not None else None


def _kind(cls: type[Any], name: str) -> str:
    """``bool``, ``int``, ``float``, ``str`` or ``int?`` (int or None) of an option field,
    from its default value (and its annotation when the default is None)."""
    f = next(f for f in fields(cls) if f.name == name)
    default = f.default if f.default is not MISSING else None
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "float" if "float" in str(f.type) else "int"
    if isinstance(default, float):
        return "float"
    if isinstance(default, str):
        return "str"
    return "float?" if "float" in str(f.type) else "int?"


def option_names(method: str) -> tuple[str, ...]:
    """The options ``method`` takes (sorted; empty for ``global``, ``none`` and names that
    are not registered)."""
    spec = _spec(method)
    return spec.option_names() if spec is not None else ()


def _check_option(method: str, name: str, value: Any) -> OptionValue:
    """``value`` of option ``name`` of ``method`` in its canonical type (ints for int
    fields, floats for float fields), else AlignRequestError naming ``options.NAME``."""
    where = f"options.{name}"
    if not isinstance(name, str):
        raise AlignRequestError("options", f"option names must be text, got {name!r}")
    if name in _RESERVED:
        raise AlignRequestError(where, _RESERVED[name])
    names = option_names(method)
    if not names:
        raise AlignRequestError(where, f"method {method!r} takes no options")
    if name not in names:
        raise AlignRequestError(where, f"unknown option of method {method!r}; "
                                       f"allowed: {', '.join(names)}")
    kind = _kind(_options_class(method), name)  # type: ignore[arg-type]
    out: OptionValue
    if value is None and kind.endswith("?"):
        out = None
    elif kind == "bool":
        if not isinstance(value, bool):
            raise AlignRequestError(where, f"must be true or false, got {value!r}")
        out = value
    elif kind in ("int", "int?"):
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise AlignRequestError(where, f"must be an integer, got {value!r}")
        out = int(value)
        if out > MAX_OPTION_INT:
            raise AlignRequestError(where, f"must be at most {MAX_OPTION_INT}, got {out}")
    elif kind in ("float", "float?"):
        if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
            raise AlignRequestError(where, f"must be a number, got {value!r}")
        out = float(value)
        if not math.isfinite(out):
            raise AlignRequestError(where, f"must be a finite number, got {value!r}")
    else:
        if not isinstance(value, str) or not _TEXT.fullmatch(value):
            raise AlignRequestError(where, f"must be a word of letters, digits, '_', '.' or '-', "
                                           f"got {value!r}")
        out = value
    return out


def _check_values(method: str, opts: Mapping[str, OptionValue]) -> None:
    """The aligner's own checks of the options together (its options class: ranges, and
    between options such as ``min_patch_valid >= sample_size``), each given field's
    :func:`~.registry.option_field` bounds and the spec's ``limits``; the error names the
    option it is about."""
    spec = _spec(method)
    if spec is None or spec.options is None or not opts:
        return
    try:
        full = spec.options(**opts)
    except AlignmentError as exc:
        text = str(exc).removeprefix("align: ")
        name = text.split(" ", 1)[0]
        raise AlignRequestError(f"options.{name}" if name in opts else "options", text) from None
    for f in fields(spec.options):
        if f.name in opts:
            _check_bounds(f.name, getattr(full, f.name), option_bounds(f))
    if spec.limits is not None:
        spec.limits(full, tuple(opts))


def _check_bounds(name: str, value: Any, b: Mapping[str, Any]) -> None:
    """``value`` of option ``name`` within its bounds ``b`` (:func:`~.registry.option_bounds`)."""
    where = f"options.{name}"
    if value is None or isinstance(value, bool):
        return
    if isinstance(value, str):
        if b["enum"] is not None and value not in b["enum"]:
            raise AlignRequestError(where, f"must be one of {', '.join(b['enum'])}, got {value!r}")
        return
    lo, hi = b["minimum"], b["maximum"]
    if lo is not None and (value <= lo if b["exclusive_minimum"] else value < lo):
        raise AlignRequestError(where, f"must be {'above' if b['exclusive_minimum'] else 'at least'} "
                                       f"{lo}, got {value!r}")
    if hi is not None and value > hi:
        raise AlignRequestError(where, f"must be at most {hi}, got {value!r}")


# ---------------------------------------------------------------------------- work model


class _WorkModels(Mapping[str, Callable[[Any, int | None], float]]):
    """The registered methods' work models (:attr:`~.registry.MethodSpec.cost`), read when used."""

    def _models(self) -> dict[str, Callable[[Any, int | None], float]]:
        from .registry import methods

        return {s.name: s.cost for s in methods() if s.cost is not None}

    def __getitem__(self, name: str) -> Callable[[Any, int | None], float]:
        return self._models()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._models())

    def __len__(self) -> int:
        return len(self._models())


#: The work model of each method that has one (``global`` and ``none`` cost one pass over
#: the pixels, whatever the request: 0 here): its options -> work units. A live view of the
#: registry (each spec's ``cost``).
WORK_MODELS: Mapping[str, Callable[[Any, int | None], float]] = _WorkModels()


def _work_of(method: str, opts: Mapping[str, OptionValue], n_pixels: int | None) -> float:
    spec = _spec(method)
    if spec is None or spec.cost is None or spec.options is None:
        return 0.0
    return float(spec.cost(spec.options(**opts), n_pixels))


def work_bound_text() -> str:
    """The work bound in words (schema descriptions, ``/api/meta``, errors)."""
    return (f"the work of one request (all its methods together) is at most {MAX_WORK:.3g} "
            f"units, about {MAX_WORK / 1e9:g} s of CPU (local: rows x cols x iterations draws "
            f"of sample_size pixels, each scored exactly; robust and planes: the same draws, "
            f"each scored on screen_pixels, plus top_k x (refine_iterations + 1) passes over "
            f"refine_pixels and polish_iterations + 1 over polish_pixels); the defaults ask "
            f"for about 0.06 s (local) and 0.02 s (robust)")


def _check_work(method: str, opts: Mapping[str, OptionValue], *, other: float = 0.0,
                where: str | None = None) -> float:
    """The work of ``method`` with ``opts`` (given options; the others at their defaults),
    else AlignRequestError naming the given option that asks for the most (``other``: the
    work of the request's other methods)."""
    work = _work_of(method, opts, None)
    if work + other <= MAX_WORK:
        return work
    base = _work_of(method, {}, None)
    # the given option whose reset to its default saves the most names the error
    gains = {n: work - _work_of(method, {k: v for k, v in opts.items() if k != n}, None)
             for n in opts}
    name = max(gains, key=lambda n: gains[n]) if gains else None
    field_name = where or (f"options.{name}" if name else "options")
    total = work + other
    raise AlignRequestError(
        field_name,
        f"asks for about {total / 1e9:.3g} s of work ({total:.3g} units"
        + (f", {other:.3g} of them by the other methods" if other else "")
        + f"; the defaults of {method} {base:.3g}); at most {MAX_WORK:.3g} units "
        f"(about {MAX_WORK / 1e9:g} s) per request: lower iterations, rows x cols, "
        f"sample_size, screen_pixels, top_k, refine_*, polish_*")


def request_work(request: AlignRequest, n_pixels: int | None = None) -> float:
    """Work units of ``request`` on ``n_pixels`` valid pixels (None: the worst over image
    sizes, what the bound :data:`MAX_WORK` is checked at); 0 for ``global`` and ``none``."""
    return _work_of(request.method, request.options, n_pixels)


def _largest(method: str, name: str, top: int) -> int:
    """The largest value of integer option ``name`` (<= ``top``) that any request may
    have: the bounds with every other integer option at its smallest."""
    bounds = _field_bounds(method)
    least = {n: int(b["minimum"] or 0) for n, (kind, b) in bounds.items()
             if kind == "int" and n != name}

    def ok(v: int) -> bool:
        try:
            _check_values(method, {**least, name: v})
            return _work_of(method, {**least, name: v}, None) <= MAX_WORK
        except (AlignRequestError, AlignmentError):
            return False

    lo, hi = int(bounds[name][1]["minimum"] or 0), top
    if not ok(lo):
        return lo
    while lo < hi:
        mid = (lo + hi + 1) // 2
        lo, hi = (mid, hi) if ok(mid) else (lo, mid - 1)
    return lo


def _field_bounds(method: str) -> dict[str, tuple[str, dict[str, Any]]]:
    """(kind, bounds) of each option of ``method``."""
    cls = _options_class(method)
    if cls is None:
        return {}
    names = set(option_names(method))
    return {f.name: (_kind(cls, f.name), option_bounds(f)) for f in fields(cls) if f.name in names}


def option_schema(method: str) -> dict[str, dict[str, Any]]:
    """The options of ``method`` as JSON-Schema-like facts (name -> ``{"type":
    "integer"|"number"|"boolean"|"string", "minimum", "maximum", "exclusiveMinimum",
    "enum", "nullable", "default", "description"}``): integer maxima are the largest value
    each may take in any request (with the other options at their smallest:
    ``MAX_OPTION_INT``, the field's own maximum, the spec's limits and :data:`MAX_WORK`);
    the options together are bounded by :data:`MAX_WORK`, which no per-field maximum can
    say."""
    cls = _options_class(method)
    if cls is None:
        return {}
    defaults = {f.name: f.default for f in fields(cls)}
    out: dict[str, dict[str, Any]] = {}
    for name, (kind, b) in sorted(_field_bounds(method).items()):
        entry: dict[str, Any] = {"default": defaults[name], "nullable": kind.endswith("?"),
                                 "description": b["description"]}
        if kind == "bool":
            entry["type"] = "boolean"
        elif kind in ("int", "int?"):
            top = min(MAX_OPTION_INT, int(b["maximum"])) if b["maximum"] is not None \
                else MAX_OPTION_INT
            entry.update(type="integer", minimum=int(b["minimum"] or 0),
                         maximum=_largest(method, name, top))
        elif kind in ("float", "float?"):
            lo = b["minimum"] if b["minimum"] is not None else 0.0
            entry.update(type="number", minimum=float(lo), exclusiveMinimum=b["exclusive_minimum"],
                         maximum=b["maximum"])
        else:
            entry.update(type="string", enum=list(b["enum"] or ()))
        out[name] = entry
    return out


def options_json_schema(method: str) -> dict[str, Any]:
    """The options of ``method`` as a JSON Schema object (draft 2020-12): each property's
    type (with ``null`` when it may be unset), default, description and bounds
    (:func:`option_schema`); no other property is allowed."""
    props: dict[str, Any] = {}
    for name, f in option_schema(method).items():
        p: dict[str, Any] = {"type": [f["type"], "null"] if f["nullable"] else f["type"],
                             "default": f["default"], "description": f["description"]}
        if f["type"] in ("integer", "number"):
            p["exclusiveMinimum" if f.get("exclusiveMinimum") else "minimum"] = f["minimum"]
            if f.get("maximum") is not None:
                p["maximum"] = f["maximum"]
        if f["type"] == "string" and f.get("enum"):
            p["enum"] = f["enum"]
        props[name] = p
    return {"type": "object", "properties": props, "additionalProperties": False}


def describe_methods() -> list[dict[str, Any]]:
    """Every registered method for people and pages (``GET /api/meta``): name, label,
    description, needs_mask, needs_intrinsics, default, metric_only, fits, its mask statements
    (``blind``, ``used``, ``ignored``: :func:`mask_statement`'s words) and its options'
    JSON Schema (:func:`options_json_schema`)."""
    from .registry import methods

    out = []
    for spec in methods():
        w = spec.wording()
        out.append({"name": spec.name, "label": spec.title, "description": spec.description,
                    "needs_mask": spec.needs_mask, "needs_intrinsics": spec.needs_intrinsics,
                    "default": spec.default, "metric_only": spec.metric_only, "fits": spec.fits,
                    "mask_statements": {"blind": w.blind, "used": w.used, "ignored": w.ignored},
                    "options": options_json_schema(spec.name)})
    return out


def parse_option(method: str, name: str, text: str) -> OptionValue:
    """Option ``name`` of ``method`` from its text form (a query value, a CLI word):
    ``true``/``false``, numbers, ``none`` for an unset optional value, words as is."""
    names = option_names(method)
    if name not in names or name in _RESERVED:
        return _check_option(method, name, text)  # raises the right message
    kind = _kind(_options_class(method), name)  # type: ignore[arg-type]
    t = text.strip()
    value: Any = t
    if kind.endswith("?") and t.lower() in ("none", "null", ""):
        value = None
    elif kind == "bool":
        low = t.lower()
        value = True if low in _TRUE else False if low in _FALSE else t
    elif kind in ("int", "int?"):
        try:
            value = int(t)
        except ValueError:
            value = t
    elif kind in ("float", "float?"):
        try:
            value = float(t)
        except ValueError:
            value = t
    return _check_option(method, name, value)


def _parse_bool(name: str, text: str) -> bool:
    low = text.strip().lower()
    if low in _TRUE:
        return True
    if low in _FALSE:
        return False
    raise AlignRequestError(name, f"must be true or false, got {text!r}")


def _fmt(value: OptionValue) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value).replace("e+", "e")  # 1e20, not 1e+20: '+' reads as a space in queries
    return str(value)


@dataclass(frozen=True)
class AlignRequest:
    """How to align a prior (see the module docstring).

    method: ``global``, ``local``, ``robust``, ``none`` (a metric prior as is) or
    ``planes`` (robust, then the suggested pane planes: always uses the glass mask).
    space: ``auto`` (the prior's own, from ``priors/NAME/prior.json``), ``depth`` or
    ``disparity``. seed: random draws of ``local`` / ``robust``, 0 .. 2**31 - 1.
    use_mask: give the glass mask to the aligner (its pixels are left out of the fit);
    False is blind, as published (``planes`` uses the mask for its pane planes either
    way). options: the method's options (name -> value), kept
    read-only and sorted by name.
    """

    method: Method = DEFAULT_METHOD
    space: SpaceChoice = "auto"
    seed: int = 0
    use_mask: bool = False
    options: Mapping[str, OptionValue] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise AlignRequestError("method", f"unknown method {self.method!r}; choose one of "
                                              f"{', '.join(METHODS)}")
        if self.space not in SPACE_CHOICES:
            raise AlignRequestError("space", f"unknown space {self.space!r}; choose auto, depth "
                                             "or disparity")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer) or not (
                0 <= self.seed <= MAX_SEED):
            raise AlignRequestError("seed", f"must be an integer in 0..{MAX_SEED}, got {self.seed!r}")
        if not isinstance(self.use_mask, bool | np.bool_):
            raise AlignRequestError("use_mask", f"must be true or false, got {self.use_mask!r}")
        if not isinstance(self.options, Mapping):
            raise AlignRequestError("options", f"must be a mapping of option names to values, "
                                               f"got {type(self.options).__name__}")
        opts = {name: _check_option(self.method, name, v) for name, v in self.options.items()}
        _check_values(self.method, opts)
        _check_work(self.method, opts)
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "use_mask", bool(self.use_mask))
        object.__setattr__(self, "options", MappingProxyType(dict(sorted(opts.items()))))

    def __reduce__(self) -> tuple[Any, tuple[dict[str, Any]]]:
        # picklable (worker processes): its options are a read-only mapping
        return (AlignRequest.from_dict, (self.to_dict(),))

    # ------------------------------------------------------------------ forms

    def to_dict(self) -> dict[str, Any]:
        """``{"method", "space", "seed", "use_mask", "options"}`` (plain JSON types)."""
        return {"method": self.method, "space": self.space, "seed": self.seed,
                "use_mask": self.use_mask, "options": dict(self.options)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> AlignRequest:
        """The request of :meth:`to_dict` form (missing keys take their defaults;
        unknown keys are refused, naming them)."""
        if not isinstance(data, Mapping):
            raise AlignRequestError("request", f"must be an object, got {type(data).__name__}")
        unknown = sorted(str(k) for k in data if k not in _REQUEST_KEYS)
        if unknown:
            raise AlignRequestError(unknown[0], f"unknown field of an alignment request; "
                                                f"known: {', '.join(_REQUEST_KEYS)}")
        opts = data.get("options") or {}
        return cls(**{k: data[k] for k in _REQUEST_KEYS[:4] if k in data}, options=opts)

    def to_json(self) -> str:
        """The canonical JSON text (sorted keys, no spaces)."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    @property
    def key(self) -> str:
        """A stable 16-hex-digit key of the request (equal requests, equal keys)."""
        return hashlib.sha1(self.to_json().encode()).hexdigest()[:16]

    def to_query(self) -> list[tuple[str, str]]:
        """URL query pairs: method, space, seed, use_mask, then ``opt.NAME`` by name."""
        pairs = [("method", self.method), ("space", self.space), ("seed", str(self.seed)),
                 ("use_mask", "true" if self.use_mask else "false")]
        pairs += [(OPTION_PREFIX + k, _fmt(v)) for k, v in self.options.items()]
        return pairs

    @classmethod
    def from_path(cls, segment: str) -> AlignRequest:
        """The request of one URL path segment: :meth:`query_string` text, or a bare
        method name (that method, every other field at its default). Strict: an unknown
        parameter is refused."""
        if segment in METHODS:
            return cls(method=segment)  # type: ignore[arg-type]
        if "=" not in segment:
            raise AlignRequestError("method", f"unknown method {segment!r}; choose one of "
                                              f"{', '.join(METHODS)}")
        return cls.from_query(segment, strict=True)

    def query_string(self) -> str:
        """:meth:`to_query` as text (``method=global&space=auto&...``); its characters
        need no escaping in a URL path or query."""
        return "&".join(f"{k}={v}" for k, v in self.to_query())

    @classmethod
    def from_query(cls, query: str | Mapping[str, str] | Iterable[tuple[str, str]], *,
                   method: str | None = None, strict: bool = False) -> AlignRequest:
        """The request of a URL query (text, a mapping or pairs). Other parameters (such
        as ``stem`` or ``prior``) are ignored, or refused naming them when ``strict``.
        ``method`` (a path's method) wins over the query's. A parameter given twice with
        different values is refused."""
        if isinstance(query, str):
            from urllib.parse import parse_qsl

            pairs = parse_qsl(query.lstrip("?"), keep_blank_values=True)
        elif isinstance(query, Mapping):
            pairs = list(query.items())
        else:
            pairs = list(query)
        seen: dict[str, str] = {}
        for k, v in pairs:
            if k in seen and seen[k] != v:
                raise AlignRequestError(k.removeprefix(OPTION_PREFIX) if k.startswith(OPTION_PREFIX)
                                        else k, f"given twice ({seen[k]!r} and {v!r})")
            seen[k] = v
        if strict:
            unknown = sorted(k for k in seen if k not in _REQUEST_KEYS[:4]
                             and not k.startswith(OPTION_PREFIX))
            if unknown:
                raise AlignRequestError(unknown[0], "unknown parameter of an alignment request; known: "
                                                    "method, space, seed, use_mask, opt.NAME")
        m = method if method is not None else seen.get("method", cls.method)
        if m not in METHODS:
            raise AlignRequestError("method", f"unknown method {m!r}; choose one of {', '.join(METHODS)}")
        seed_text = seen.get("seed", "0").strip()
        try:
            seed = int(seed_text)
        except ValueError:
            raise AlignRequestError("seed", f"must be an integer in 0..{MAX_SEED}, got {seed_text!r}") \
                from None
        options = {k[len(OPTION_PREFIX):]: v for k, v in seen.items() if k.startswith(OPTION_PREFIX)}
        parsed = {name: parse_option(m, name, text) for name, text in options.items()}
        return cls(method=m,  # type: ignore[arg-type]
                   space=seen.get("space", "auto"),  # type: ignore[arg-type]
                   seed=seed, use_mask=_parse_bool("use_mask", seen.get("use_mask", "false")),
                   options=parsed)

    # ------------------------------------------------------------------ helpers

    def with_space(self, space: Space) -> AlignRequest:
        """This request in ``space`` when it says ``auto`` (the prior's space), else as is."""
        return replace(self, space=space) if self.space == "auto" else self

    def fit_space(self, prior_space: Space) -> Space:
        """The space the prior is fitted in: the request's, or ``prior_space`` for auto."""
        return prior_space if self.space == "auto" else self.space  # type: ignore[return-value]

    def describe(self) -> str:
        """One line for people: ``global, seed 0, glass mask not used (blind)``."""
        opts = ", ".join(f"{k}={_fmt(v)}" for k, v in self.options.items())
        space = "" if self.space == "auto" else f", {self.space} space"
        return (f"{self.method}{space}, seed {self.seed}, "
                f"{mask_statement(self.use_mask, method=self.method)}"
                + (f", options {opts}" if opts else ""))


def requests_for(methods: Sequence[str], *, space: str = "auto", seed: int = 0,
                 use_mask: bool = False,
                 options: Mapping[str, Mapping[str, Any]] | None = None) -> tuple[AlignRequest, ...]:
    """One request per method, sharing space, seed and use_mask; ``options`` per method
    (a method's options name it: ``{"robust": {"iterations": 32}}``). Options of a method
    not in ``methods`` are refused, and so are requests whose methods together ask for more
    than :data:`MAX_WORK` (the error names the costliest method's options)."""
    opts = dict(options or {})
    extra = sorted(set(opts) - set(methods))
    if extra:
        raise AlignRequestError(f"options.{extra[0]}", "options of a method that is not requested")
    reqs = tuple(AlignRequest(method=m, space=space, seed=seed,  # type: ignore[arg-type]
                              use_mask=use_mask, options=opts.get(m) or {}) for m in methods)
    works = [request_work(r) for r in reqs]
    if sum(works) > MAX_WORK:
        i = max(range(len(reqs)), key=lambda k: works[k])
        _check_work(reqs[i].method, reqs[i].options, other=sum(works) - works[i],
                    where=f"options.{reqs[i].method}")
    return reqs


def align_request(
    prior: npt.NDArray[np.floating[Any]],
    raw_m: npt.NDArray[np.floating[Any]],
    request: AlignRequest,
    *,
    glass_mask: npt.NDArray[Any] | None = None,
    prior_space: Space | None = None,
    intrinsics: Intrinsics | None = None,
) -> Alignment:
    """Align ``prior`` to ``raw_m`` as ``request`` says: the one call every consumer makes.

    prior: (H, W) float prior (its space: ``request.space``, or ``prior_space`` when the
    request says auto). raw_m: (H, W) float sensor depth, meters, 0 / NaN = no reading.
    glass_mask: (H, W) instance ids, 0 = not glass; given to the aligner only when
    ``request.use_mask`` (and never to ``none``); ``planes`` always needs it, and
    ``intrinsics`` (the sample's camera), for its pane planes
    (:func:`~glassrecon_core.alignment.planes.align_planes`). Returns the
    :class:`~glassrecon_core.alignment.Alignment` (depth (H, W) float32 meters, 0 = invalid);
    AlignmentError when it cannot align (also ``planes`` without a mask or intrinsics),
    AlignRequestError for an auto space without ``prior_space`` or a mask asked for but
    not given."""
    if request.space == "auto":
        if prior_space is None:
            raise AlignRequestError("space", "auto: give the prior's space (prior.json)")
        space: Space = prior_space
    else:
        space = request.space  # type: ignore[assignment]
    spec = get_method(request.method)
    mask = None
    if request.use_mask and spec.fits:
        if glass_mask is None:
            raise AlignRequestError("use_mask", "the request uses the glass mask but none was given")
        mask = glass_mask
    return run_method(spec, prior, raw_m, space=space, seed=request.seed,
                      options=dict(request.options), mask=mask,
                      glass_mask=glass_mask if spec.needs_mask else None,
                      intrinsics=intrinsics if spec.needs_intrinsics else None)
