"""A body that json.loads refuses is answered 422 saying what was wrong with it: nesting
too deep, an integer too long, text that is not UTF-8 (not one message for all three)."""

from __future__ import annotations

import json
import sys
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.errors import json_failure, json_nesting_depth

from .conftest import STEMS, Env

ROUTES = [("POST", f"/api/samples/{STEMS[0]}/fit"), ("PUT", f"/api/samples/{STEMS[1]}/annotation"),
          ("POST", "/api/users")]


def _post(env: Env, method: str, path: str, body: bytes, *, field: str | None = "body") -> Any:
    r = env.client.request(method, path, content=body,
                           headers={**env.h("admin"), "Content-Type": "application/json"})
    assert r.status_code == 422, (r.status_code, r.text)
    out = r.json()
    if field is not None:
        assert out["field"] == field, out
    return out["detail"]


@pytest.mark.parametrize(("method", "path"), ROUTES)
def test_deep_nesting_says_how_deep(env: Env, method: str, path: str) -> None:
    for body in (b"[" * 100_000 + b"]" * 100_000, b"[" * 100_000, b'{"a":' * 50_000 + b"1"):
        detail = _post(env, method, path, body)
        assert "nested" in detail and "levels deep" in detail, detail
        assert "UTF-8" not in detail
    assert "nested 100000 levels deep" in _post(env, method, path, b"[" * 100_000 + b"]" * 100_000)
    assert "nested 50000 levels deep" in _post(env, method, path, b'{"a":' * 50_000 + b"1")


@pytest.mark.parametrize(("method", "path"), ROUTES)
def test_huge_integer_says_integer_too_long(env: Env, method: str, path: str) -> None:
    limit = sys.get_int_max_str_digits()
    for body in (b"7" * 5000, b'{"instances": [], "version": ' + b"1" * 5000 + b"}",
                 b'{"instances": [{"points": [[' + b"9" * 4301 + b', 1]]}]}'):
        detail = _post(env, method, path, body)
        assert f"integer with more than {limit} digits" in detail, detail
        assert "UTF-8" not in detail
    assert "(it has 5000)" in _post(env, method, path, b"7" * 5000)


@pytest.mark.parametrize(("method", "path"), ROUTES)
def test_text_that_is_not_utf8_still_says_so(env: Env, method: str, path: str) -> None:
    detail = _post(env, method, path, b'{"instances": "\xff\xfe"}')
    assert "not UTF-8 text" in detail and "0xff at offset 15" in detail, detail
    assert "not UTF-8 text" in _post(env, method, path, "{\"name\": \"é\"}".encode("latin-1"))


def test_malformed_json_keeps_the_parsers_message(env: Env) -> None:
    detail = _post(env, "POST", f"/api/samples/{STEMS[0]}/fit", b'{"instances": [}')
    assert detail.startswith("body: invalid JSON (") and "UTF-8" not in detail


def test_deep_but_parseable_bodies_are_validated_as_usual(env: Env) -> None:
    detail = _post(env, "POST", f"/api/samples/{STEMS[0]}/fit",
                   json.dumps({"instances": [{"points": [[[[[[1]]]]]]}]}).encode(), field=None)
    assert detail.startswith("instances[0].points[0]"), detail
    detail = _post(env, "POST", f"/api/samples/{STEMS[0]}/fit", b"[" * 200 + b"]" * 200)
    assert "invalid JSON" not in detail and "JSON object" in detail


def test_failure_words_for_other_causes() -> None:
    assert json_failure(None, b"") == "the body could not be parsed"
    assert json_failure(ValueError("odd\nsecond line"), b"") == "ValueError: odd"


_values = st.recursive(
    st.none() | st.integers() | st.text(alphabet="[]{}\"\\ab,:", max_size=6),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(
        st.text(alphabet="[]{}\"\\a", max_size=3), inner, max_size=3),
    max_leaves=12,
)


def _depth(v: Any) -> int:
    if isinstance(v, list):
        return 1 + max((_depth(x) for x in v), default=0)
    if isinstance(v, dict):
        return 1 + max((_depth(x) for x in v.values()), default=0)
    return 0


@settings(max_examples=200, deadline=None)
@given(value=_values)
def test_nesting_depth_ignores_brackets_in_strings(value: Any) -> None:
    assert json_nesting_depth(json.dumps(value).encode()) == _depth(value)
    assert json_nesting_depth(json.dumps(value, ensure_ascii=False).encode()) == _depth(value)
