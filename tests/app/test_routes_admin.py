"""Users and tokens through the API (admin only), the audit log, reindexing."""

from __future__ import annotations

from .conftest import Env


def test_admin_manages_users(env: Env) -> None:
    c, h = env.client, env.h("admin")
    r = c.post("/api/users", json={"name": "dora", "role": "annotator"}, headers=h)
    assert r.status_code == 201, r.text
    token = r.json()["token"]
    assert c.get("/api/me", headers={"Authorization": f"Bearer {token}"}).json()["name"] == "dora"
    names = [u["name"] for u in c.get("/api/users", headers=h).json()]
    assert "dora" in names and all("token" not in u for u in c.get("/api/users", headers=h).json())
    assert c.post("/api/users", json={"name": "dora", "role": "admin"}, headers=h).status_code == 409
    r = c.post("/api/users/dora/token", headers=h)
    new = r.json()["token"]
    assert new != token
    assert c.get("/api/me", headers={"Authorization": f"Bearer {token}"}).status_code == 401
    assert c.get("/api/me", headers={"Authorization": f"Bearer {new}"}).status_code == 200
    r = c.patch("/api/users/dora", json={"role": "reviewer"}, headers=h)
    assert r.json()["role"] == "reviewer"
    assert c.get("/api/me", headers={"Authorization": f"Bearer {new}"}).json()["role"] == "reviewer"
    c.patch("/api/users/dora", json={"active": False}, headers=h)
    assert c.get("/api/me", headers={"Authorization": f"Bearer {new}"}).status_code == 401
    actions = [e["action"] for e in c.get("/api/audit?action=user", headers=h).json()["items"]]
    assert actions[:3] == ["user.update", "user.update", "user.token"]


def test_user_api_errors(env: Env) -> None:
    c, h = env.client, env.h("admin")
    assert c.post("/api/users/ghost/token", headers=h).status_code == 404
    assert c.patch("/api/users/ghost", json={"active": False}, headers=h).status_code == 404
    for body, field in (({"name": "x"}, "role"), ({"name": "x", "role": "root"}, "role"),
                        ({"name": "../x", "role": "admin"}, "name"), ({"role": "admin"}, "name")):
        r = c.post("/api/users", json=body, headers=h)
        assert r.status_code == 422 and r.json()["field"] == field, (body, r.text)
    r = c.patch("/api/users/admin", json={"active": False}, headers=h)
    assert r.status_code == 409 and "admin" in r.json()["detail"]


def test_audit_filters_and_paging(env: Env) -> None:
    c = env.client
    page = c.get("/api/audit?limit=2", headers=env.h("reviewer")).json()
    assert page["total"] >= 3 and len(page["items"]) == 2
    imports = c.get("/api/audit?action=annotation.import", headers=env.h("reviewer")).json()
    assert imports["total"] == 3
    one = c.get("/api/audit?stem=synth_0000", headers=env.h("reviewer")).json()
    assert {e["target"] for e in one["items"]} == {"synth_0000"}
    assert c.get("/api/audit?stem=nope", headers=env.h("reviewer")).status_code == 404


def test_reindex(env: Env) -> None:
    assert env.client.post("/api/reindex", headers=env.h("admin")).json() == {"added": 0}
