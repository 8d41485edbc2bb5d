"""Every route says what it answers: a JSON answer has a response model (a named schema,
not a free-form object), any other answer its media types."""

from __future__ import annotations

from typing import Any

from .conftest import Env

REF = "#/components/schemas/"
#: Files served as stored (a map's map_info.json is JSON, but no answer of the API).
STORED_FILES = {"/api/nav/{name}/{file}"}


def _named(schema: dict[str, Any]) -> bool:
    if schema.get("type") == "array":
        return _named(schema.get("items", {}))
    return str(schema.get("$ref", "")).startswith(REF)


def test_every_answer_has_a_model_or_a_media_type(env: Env) -> None:
    spec = env.client.get("/openapi.json", headers=env.h("annotator")).json()
    seen = 0
    for path, ops in spec["paths"].items():
        for method, op in ops.items():
            for code, resp in op["responses"].items():
                if not code.startswith("2"):
                    continue
                seen += 1
                content = resp.get("content", {})
                if code == "204":
                    assert not content, (method, path)
                    continue
                assert content, (method, path, code, "no media type")
                for media, body in content.items():
                    if media == "application/json" and path not in STORED_FILES:
                        assert _named(body.get("schema", {})), (method, path, body)
    assert seen >= 35


def test_models_are_the_services_own(env: Env) -> None:
    """The typed answers of compare, benchmark and navigation are in the schema."""
    schemas = env.client.get("/openapi.json", headers=env.h("annotator")).json()["components"]["schemas"]
    assert {"AlignResult", "MethodResult", "MethodFailure", "BenchmarkStatus", "JobOut",
            "BenchmarkReport", "NavOverview", "NavMap", "ReindexOut"} <= set(schemas)
    job = schemas["JobOut"]["properties"]
    assert "heartbeat" not in job and "pid" not in job and "fraction" in job
