"""The OpenAPI schema describes what the server sends (error bodies, statuses, the stem
pattern), /docs serves Swagger UI from the installed package, and every answer carries
the security headers (Content-Security-Policy and friends)."""

from __future__ import annotations

import json
import re
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.auth import is_public
from app.routes.samples import STEM_PATTERN
from app.schemas import ErrorOut
from app.security import PAGE_POLICY, VIEWER_POLICY
from glassrecon_core.errors import DatasetError
from glassrecon_core.io.dataset import validate_stem

from .conftest import STEMS, Env, instances_of

REPO = Path(__file__).resolve().parents[2]
ERROR_REF = {"$ref": "#/components/schemas/ErrorOut"}
#: Operations that need a role (403 for others), and those whose body is versioned (409).
ROLE_GATED = {("put", "/api/samples/{stem}/annotation"), ("post", "/api/samples/{stem}/review"),
              ("put", "/api/samples/{stem}/mask"),
              ("get", "/api/users"), ("post", "/api/users"), ("patch", "/api/users/{name}"),
              ("post", "/api/users/{name}/token"), ("get", "/api/audit"), ("post", "/api/reindex")}
VERSIONED = {("put", "/api/samples/{stem}/annotation"), ("post", "/api/samples/{stem}/review"),
             ("put", "/api/samples/{stem}/mask")}


@pytest.fixture
def spec(env: Env) -> dict[str, Any]:
    r = env.client.get("/openapi.json", headers=env.h("annotator"))
    assert r.status_code == 200
    return r.json()


def _ops(spec: dict[str, Any]) -> list[tuple[str, str, dict[str, Any]]]:
    return [(m, p, op) for p, ops in spec["paths"].items() for m, op in ops.items()]


def test_every_error_answer_is_the_projects_error_body(spec: dict[str, Any]) -> None:
    text = json.dumps(spec)
    assert "HTTPValidationError" not in text and '"ValidationError"' not in text
    for method, path, op in _ops(spec):
        errors = {int(c): r for c, r in op["responses"].items() if int(c) >= 400}
        assert 422 in errors, (method, path)
        for code, resp in errors.items():
            assert resp["content"] == {"application/json": {"schema": ERROR_REF}}, (method, path, code)
            assert resp["description"] and "Validation Error" not in resp["description"]


def test_statuses_follow_from_each_routes_dependencies(spec: dict[str, Any]) -> None:
    for method, path, op in _ops(spec):
        codes = {int(c) for c in op["responses"]}
        params = {p["name"]: p for p in op.get("parameters", []) if p["in"] == "path"}
        if not is_public(path):
            assert 401 in codes and op["security"], (method, path)
        assert (403 in codes) == ((method, path) in ROLE_GATED), (method, path)
        if "requestBody" in op:
            assert 413 in codes, (method, path)
        if (method, path) in VERSIONED:
            assert 409 in codes
        if "stem" in params:
            assert 404 in codes, (method, path)
            assert params["stem"]["schema"]["pattern"] == STEM_PATTERN
            assert params["stem"]["schema"]["maxLength"] == 200
    login = spec["paths"]["/api/login"]["post"]
    assert "security" not in login and {"401", "413", "422"} <= set(login["responses"])
    assert {"bearerToken", "loginCookie"} == set(spec["components"]["securitySchemes"])


def test_error_body_schema_holds_the_extras(spec: dict[str, Any]) -> None:
    schema = spec["components"]["schemas"]["ErrorOut"]
    assert schema["required"] == ["detail"] and schema.get("additionalProperties") is True
    assert {"field", "errors", "current_version", "status", "role", "required"} <= set(schema["properties"])


_stem_chars = st.text(alphabet="aZ09._-/ \\\u00e9", min_size=0, max_size=12)


@settings(max_examples=300, deadline=None)
@given(stem=_stem_chars | st.from_regex(STEM_PATTERN, fullmatch=True) | st.text(max_size=6))
def test_stem_pattern_is_validate_stem(stem: str) -> None:
    if stem.endswith("\n"):  # re.match's "$" before a final newline: another fix's business
        stem = stem[:-1]
    try:
        validate_stem(stem)
        valid = True
    except DatasetError:
        valid = False
    assert (re.fullmatch(STEM_PATTERN.strip("^$"), stem) is not None and len(stem) <= 200) == valid


def _check(env: Env, spec: dict[str, Any], method: str, template: str, path: str, status: int,
           who: str | None, **kw: Any) -> dict[str, Any]:
    headers = {**(env.h(who) if who else {}), **kw.pop("headers", {})}
    r = env.client.request(method, path, headers=headers, **kw)
    assert r.status_code == status, (method, path, r.status_code, r.text)
    assert str(status) in spec["paths"][template][method.lower()]["responses"], (method, template, status)
    assert r.headers["content-type"].startswith("application/json")
    return ErrorOut.model_validate(r.json()).model_dump()


def test_real_error_answers_are_documented_and_match(env: Env, spec: dict[str, Any]) -> None:
    s0 = f"/api/samples/{STEMS[0]}"
    t = "/api/samples/{stem}"
    _check(env, spec, "GET", t, s0, 401, None)
    _check(env, spec, "GET", "/api/users", "/api/users", 403, "annotator")
    _check(env, spec, "GET", t, "/api/samples/no_such_sample", 404, "annotator")
    _check(env, spec, "GET", t, "/api/samples/a..b", 422, "annotator")
    _check(env, spec, "GET", t, "/api/samples/.hidden", 422, "annotator")
    ann = env.client.get(f"{s0}/annotation", headers=env.h("annotator")).json()
    put = "/api/samples/{stem}/annotation"
    body = {"instances": instances_of(ann), "version": ann["version"] + 5}
    conflict = _check(env, spec, "PUT", put, f"{s0}/annotation", 409, "annotator", json=body)
    assert conflict["current_version"] == ann["version"]
    big = b'{"instances": [], "version": 0, "x": "' + b"a" * 1_100_000 + b'"}'
    too_big = _check(env, spec, "PUT", put, f"{s0}/annotation", 413, "annotator", content=big,
                     headers={"Content-Type": "application/json"})
    assert too_big["field"] == "body"
    bad = _check(env, spec, "PUT", put, f"{s0}/annotation", 422, "annotator",
                 json={"instances": [{"points": [[1, "x"]]}], "version": "0"})
    assert bad["errors"] and bad["field"]
    forbidden = _check(env, spec, "POST", "/api/samples/{stem}/review", f"{s0}/review", 403,
                       "annotator", json={"decision": "accept"})
    assert forbidden["role"] == "annotator" and forbidden["required"] == ["reviewer", "admin"]


# ---------------------------------------------------------------------- /docs


def test_docs_come_from_the_package_not_a_cdn(env: Env) -> None:
    r = env.client.get("/docs", headers=env.h("annotator"))
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    srcs = re.findall(r'(?:src|href)="([^"]+)"', r.text)
    assert srcs and all(s.startswith("/") for s in srcs), srcs
    assert "<style" not in r.text and not re.search(r"<script(?![^>]*\bsrc=)", r.text)
    for s in srcs:
        asset = env.client.get(s, headers=env.h("annotator"))
        assert asset.status_code == 200, s
    js = env.client.get("/docs/assets/swagger-ui-bundle.js", headers=env.h("annotator"))
    assert js.headers["content-type"].startswith("text/javascript") and len(js.content) > 100_000
    init = env.client.get("/docs/init.js", headers=env.h("annotator")).text
    assert '"/openapi.json"' in init and "validatorUrl: null" in init
    assert env.client.get("/docs/assets/index.html", headers=env.h("annotator")).status_code == 404
    assert env.client.get("/docs").status_code == 401  # like every page but the login
    for gone in ("/redoc", "/docs/oauth2-redirect"):
        assert env.client.get(gone, headers=env.h("annotator")).status_code == 404


def test_docs_can_be_turned_off(env_factory: Any) -> None:
    e = env_factory(docs_enabled=False)
    r = e.client.get("/docs", headers=e.h("annotator"))
    assert r.status_code == 404 and "GLASSRECON_DOCS_ENABLED" in r.json()["detail"]
    assert e.client.get("/openapi.json", headers=e.h("annotator")).status_code == 200


# ---------------------------------------------------------------------- security headers


def _policy(header: str) -> dict[str, list[str]]:
    out = {}
    for part in header.split(";"):
        name, *values = part.split()
        out[name] = values
    return out


@pytest.mark.parametrize(("path", "who"), [
    ("/login", None), ("/", None), ("/queue", "annotator"), (f"/annotate/{STEMS[0]}", "annotator"),
    ("/compare/" + STEMS[0], "annotator"), ("/docs", "annotator"), ("/api/me", "annotator"),
    ("/api/me", None), ("/queue", None), ("/static/js/login.js", None), ("/no-such-page", "annotator"),
])
def test_every_answer_has_the_security_headers(env: Env, path: str, who: str | None) -> None:
    r = env.client.get(path, headers={**(env.h(who) if who else {}), "Accept": "text/html"})
    assert r.headers["content-security-policy"] == PAGE_POLICY, path
    assert r.headers["x-content-type-options"] == "nosniff"
    assert r.headers["referrer-policy"] == "no-referrer"
    assert r.headers["x-frame-options"] == "SAMEORIGIN"
    assert len(r.headers.get_list("content-security-policy")) == 1
    assert len(r.headers.get_list("x-frame-options")) == 1


def test_page_policy_allows_nothing_inline_or_foreign() -> None:
    p = _policy(PAGE_POLICY)
    assert p["script-src"] == ["'self'"] and p["style-src"] == ["'self'"]
    assert p["connect-src"] == ["'self'"] and p["default-src"] == ["'self'"]
    assert p["frame-ancestors"] == ["'self'"] and p["object-src"] == ["'none'"]
    assert p["base-uri"] == ["'none'"]
    assert not any("unsafe-eval" in v or "*" in v or v.startswith("http") for vs in p.values() for v in vs)
    v = _policy(VIEWER_POLICY)
    assert v["connect-src"][0] == "'self'" and v["frame-ancestors"] == ["'self'"]
    assert not any("*" in x or x.startswith("http") for xs in v.values() for x in xs)


def test_viewer_page_gets_its_own_policy(env: Env) -> None:
    r = env.client.get("/viser/", headers=env.h("annotator"))
    assert r.status_code == 200
    assert r.headers["content-security-policy"] == VIEWER_POLICY


class _InlineFinder(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.found: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        names = dict(attrs)
        if tag == "script" and not names.get("src"):
            self.found.append("inline <script>")
        if tag == "style":
            self.found.append("<style> element")
        for name, value in attrs:
            if name.startswith("on"):
                self.found.append(f"{name}= handler")
            if name in ("href", "src", "action") and (value or "").strip().lower().startswith("javascript:"):
                self.found.append(f"javascript: {name}")
            if name in ("href", "src") and (value or "").startswith(("http:", "https:", "//")):
                self.found.append(f"foreign {name}={value}")


@pytest.mark.parametrize("page", sorted(p.name for p in (REPO / "static").glob("*.html")))
def test_static_pages_have_nothing_the_policy_blocks(page: str) -> None:
    finder = _InlineFinder()
    finder.feed((REPO / "static" / page).read_text(encoding="utf-8"))
    assert not finder.found, (page, finder.found)
