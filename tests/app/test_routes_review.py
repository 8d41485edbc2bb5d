"""POST /api/samples/{stem}/review: accept, reject (reason + comment), 403/404/409/422."""

from __future__ import annotations

from .conftest import STEMS, Env, instances_of

STEM = STEMS[1]
REVIEW = f"/api/samples/{STEM}/review"


def test_accept(env: Env) -> None:
    r = env.client.post(REVIEW, json={"decision": "accept", "version": 1},
                        headers=env.h("reviewer"))
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["status"] == "accepted" and out["version"] == 1
    assert out["review"]["reviewer"] == "reviewer" and out["review"]["decision"] == "accept"
    detail = env.client.get(f"/api/samples/{STEM}", headers=env.h("annotator")).json()
    assert detail["status"] == "accepted" and detail["last_review"]["decision"] == "accept"


def test_reject_needs_a_reason_and_keeps_the_comment(env: Env) -> None:
    r = env.client.post(REVIEW, json={"decision": "reject"}, headers=env.h("reviewer"))
    assert r.status_code == 422 and r.json()["field"] == "reason"
    r = env.client.post(REVIEW, json={"decision": "reject", "reason": "plane does not fit",
                                      "comment": "the top-left click is on the wall"},
                        headers=env.h("reviewer"))
    assert r.status_code == 200
    listed = env.client.get("/api/samples?status=rejected", headers=env.h("annotator")).json()
    assert [i["stem"] for i in listed["items"]] == [STEM]
    last = listed["items"][0]["last_review"]
    assert last["reason"] == "plane does not fit" and "top-left" in last["comment"]
    reviews = env.client.get(f"/api/samples/{STEM}/reviews", headers=env.h("annotator")).json()
    assert len(reviews) == 1 and reviews[0]["decision"] == "reject"


def test_review_errors(env: Env) -> None:
    c = env.client
    assert c.post(REVIEW, json={"decision": "accept"}, headers=env.h("annotator")).status_code == 403
    assert c.post("/api/samples/none/review", json={"decision": "accept"},
                  headers=env.h("reviewer")).status_code == 404
    for body, field in (({"decision": "maybe"}, "decision"), ({}, "decision"),
                        ({"decision": "reject", "reason": "x" * 300}, "reason"),
                        ({"decision": "accept", "version": "1"}, "version")):
        r = c.post(REVIEW, json=body, headers=env.h("reviewer"))
        assert r.status_code == 422 and r.json()["field"] == field, (body, r.text)
    r = c.post(REVIEW, json={"decision": "accept", "version": 5}, headers=env.h("reviewer"))
    assert r.status_code == 409 and r.json()["current_version"] == 1
    # in progress: not reviewable
    items = instances_of(c.get(f"/api/samples/{STEM}/annotation", headers=env.h("annotator")).json())
    c.put(f"/api/samples/{STEM}/annotation", json={"version": 1, "instances": items},
          headers=env.h("annotator"))
    r = c.post(REVIEW, json={"decision": "accept"}, headers=env.h("reviewer"))
    assert r.status_code == 409 and r.json()["status"] == "in_progress"


def test_review_is_audited(env: Env) -> None:
    env.client.post(REVIEW, json={"decision": "reject", "reason": "other", "comment": "c"},
                    headers=env.h("reviewer"))
    page = env.client.get("/api/audit?action=review", headers=env.h("admin")).json()
    assert page["total"] == 1
    e = page["items"][0]
    assert e["user"] == "reviewer" and e["target"] == STEM
    assert e["before"]["status"] == "labeled" and e["after"]["status"] == "rejected"
