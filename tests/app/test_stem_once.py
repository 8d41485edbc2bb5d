"""One way through (issue 25): a sample's stem (and a prior's name) is parsed once where it
enters, into a value (``glassrecon_core.io.dataset.Stem`` / ``PriorName``) that the routes get
from a path dependency and the services and ``sample_paths`` take without checking again;
``POST /api/samples/{stem}/align`` reads the sample, its GT and the prior once, however many
methods it aligns. Bad stems answer exactly as before."""

from __future__ import annotations

import pickle
import re
from typing import Any

import pytest

from app.routes.samples import STEM_PATTERN
from app.services import compare as compare_mod
from app.services.samples import SampleStore, check_stem
from glassrecon_core.errors import DatasetError
from glassrecon_core.io import dataset
from glassrecon_core.io.dataset import sample_paths

from .conftest import STEMS, Env

PRIOR = "synthetic-depth"


def test_a_stem_is_a_str_parsed_once() -> None:
    from glassrecon_core.io.dataset import PriorName, Stem

    s = Stem.parse("synth_0000")
    assert isinstance(s, str) and s == "synth_0000" and f"{s}.png" == "synth_0000.png"
    assert Stem(s) is s and check_stem(s) is s
    assert dataset.validate_stem(s) == s and type(dataset.validate_stem(s)) is str  # the old contract
    assert pickle.loads(pickle.dumps(s)) == s and type(pickle.loads(pickle.dumps(s))) is Stem
    assert sample_paths("/d", s).stem == s and type(sample_paths("/d", s).stem) is str  # data: plain
    for bad in ("a..b", "../x", "/abs", "", "a/b", ".x", "x" * 201, "a\n"):
        with pytest.raises(DatasetError, match=re.escape(f"invalid sample name {bad!r}: use letters")):
            Stem.parse(bad)
    p = PriorName.parse("synthetic-depth")
    assert isinstance(p, str) and PriorName(p) is p and dataset.validate_prior_name(p) == p
    with pytest.raises(DatasetError, match="invalid prior name 'a..b'"):
        PriorName.parse("a..b")


class _Counting:
    """Stands in for the stem pattern: counts the checks of each stem."""

    def __init__(self, real: re.Pattern[str]) -> None:
        self.real = real
        self.calls: list[str] = []

    def fullmatch(self, text: str) -> Any:
        self.calls.append(text)
        return self.real.fullmatch(text)


def _count(monkeypatch: pytest.MonkeyPatch, obj: Any, name: str) -> list[Any]:
    calls: list[Any] = []
    real = getattr(obj, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(obj, name, wrapper)
    return calls


def test_post_align_checks_the_stem_once_and_reads_each_input_once(
        env: Env, monkeypatch: pytest.MonkeyPatch) -> None:
    stem = STEMS[1]
    pattern = _Counting(dataset._STEM_RE)
    monkeypatch.setattr(dataset, "_STEM_RE", pattern)
    loads = _count(monkeypatch, SampleStore, "load")
    gts = _count(monkeypatch, dataset, "read_gt")
    priors = _count(monkeypatch, dataset, "read_prior")
    body = {"prior": PRIOR, "methods": ["global", "local", "robust"], "seed": 11,
            "options": {"local": {"iterations": 3}, "robust": {"iterations": 3}}}
    r = env.client.post(f"/api/samples/{stem}/align", json=body, headers=env.h("annotator"))
    assert r.status_code == 200, r.text
    assert [m.get("cached") for m in r.json()["methods"]] == [False, False, False]
    assert pattern.calls.count(stem) == 1, pattern.calls  # the route's dependency, nothing after
    assert len(loads) == 1 and len(gts) <= 1 and len(priors) == 1, (loads, gts, priors)
    # the value stays a parameter: the cached sample holds a plain str (viser's encoder
    # refuses str subclasses; the 3D view reads the same cache)
    assert type(env.services.store.load(stem).sample.stem) is str
    # and a plain str given to a service is still checked (the same 422 as before)
    with pytest.raises(Exception, match="invalid sample name 'a..b'"):
        env.services.compare.align("a..b", PRIOR, [])


def test_the_services_take_the_stem_without_checking_it_again(
        env: Env, monkeypatch: pytest.MonkeyPatch) -> None:
    from glassrecon_core.io.dataset import Stem

    pattern = _Counting(dataset._STEM_RE)
    stem = Stem.parse(STEMS[0])
    monkeypatch.setattr(dataset, "_STEM_RE", pattern)
    env.services.compare.align(stem, PRIOR, compare_mod.make_requests(["global"]))
    env.services.store.load(stem)
    assert pattern.calls == []


@pytest.mark.parametrize("path", ["/api/samples/a..b", "/api/samples/a..b/align",
                                  "/api/samples/.x/rgb.png", f"/api/samples/{'x' * 201}"])
def test_a_bad_stem_answers_as_before(env: Env, path: str) -> None:
    if path.endswith("/align"):
        r = env.client.post(path, json={"prior": PRIOR}, headers=env.h("annotator"))
    else:
        r = env.client.get(path, headers=env.h("annotator"))
    assert r.status_code == 422, r.text
    want = ("stem: String should have at most 200 characters" if "x" * 201 in path
            else f"stem: String should match pattern '{STEM_PATTERN}'")
    assert r.json()["detail"] == want and r.json()["field"] == "stem", r.json()
