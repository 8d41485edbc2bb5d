"""No user input causes a 500: random JSON bodies, query strings and path segments."""

from __future__ import annotations

import json
from typing import Any
from urllib.parse import quote

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from .conftest import STEMS, Env

_json = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=True)
    | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4)
    | st.dictionaries(st.sampled_from(["instances", "mask_id", "points", "version", "submit",
                                       "decision", "reason", "x"]), children, max_size=4),
    max_leaves=20,
)
_point = st.lists(st.one_of(st.floats(-50, 250), st.integers(-5, 200), st.text(max_size=2)),
                  min_size=0, max_size=3)
_instance = st.fixed_dictionaries(
    {"points": st.lists(_point, max_size=6)},
    optional={"mask_id": st.one_of(st.none(), st.integers(-2, 5), st.text(max_size=2))},
)
_body = st.one_of(
    _json,
    st.fixed_dictionaries({"instances": st.lists(_instance, max_size=3)},
                          optional={"version": st.integers(-1, 3), "submit": st.booleans()}),
)
FUZZ = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])
OK = {200, 201, 204, 304, 404, 409, 413, 422}


def _send(env: Env, method: str, path: str, body: Any, who: str = "admin") -> int:
    data = json.dumps(body, allow_nan=True).encode()
    r = env.client.request(method, path, content=data,
                           headers={**env.h(who), "Content-Type": "application/json"})
    assert r.status_code in OK, (method, path, body, r.status_code, r.text)
    return r.status_code


@FUZZ
@given(body=_body)
def test_fit_and_save_bodies(env: Env, body: Any) -> None:
    _send(env, "POST", f"/api/samples/{STEMS[0]}/fit", body)
    _send(env, "PUT", f"/api/samples/{STEMS[1]}/annotation", body)
    _send(env, "POST", f"/api/samples/{STEMS[2]}/review", body)


@FUZZ
@given(seg=st.text(min_size=1, max_size=30), q=st.text(max_size=20))
def test_path_segments_and_queries(env: Env, seg: str, q: str) -> None:
    s, qq = quote(seg, safe=""), quote(q, safe="")
    for path in (f"/api/samples/{s}", f"/api/samples/{s}/rgb.png", f"/api/samples/{s}/mask.png",
                 f"/api/samples/{STEMS[0]}/depth/{s}.png", f"/api/samples?status={qq}",
                 f"/api/samples?limit={qq}&q={qq}", f"/api/samples/{STEMS[0]}/depth/raw.png?min={qq}&max=2",
                 f"/api/audit?stem={qq}", f"/{s}"):
        r = env.client.get(path, headers=env.h("admin"))
        assert r.status_code in OK | {401}, (path, r.status_code, r.text)
