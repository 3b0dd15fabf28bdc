"""GET /api/methods lists the registered estimators, and every method field of the API accepts
exactly those (docs/api.md)."""

from __future__ import annotations

from kneetrack import estimators


def test_methods_lists_the_registered_estimators(client):
    r = client.get("/api/methods")
    assert r.status_code == 200
    body = r.json()
    assert body == [
        {"name": "fusion", "label": "Fusion (default)", "needs_calibration": False, "default": True},
        {"name": "paper", "label": "Paper EKF (Jakob 2013)", "needs_calibration": True, "default": False},
    ]
    assert [m["name"] for m in body] == list(estimators.names())


def test_the_api_offers_the_registered_methods(client):
    schema = client.get("/openapi.json").json()
    upload = schema["paths"]["/api/sessions/{session_id}/recordings"]["post"]["requestBody"]
    method = upload["content"]["multipart/form-data"]["schema"]["properties"]["method"]
    assert method["enum"] == list(estimators.names()) and method["default"] == estimators.default()
    reprocess = schema["components"]["schemas"]["ReprocessRequest"]["properties"]["method"]
    assert reprocess["enum"] == list(estimators.names()) and reprocess["default"] == estimators.default()


def test_an_unknown_method_is_told_with_the_known_ones(client):
    r = client.post("/api/recordings/999/reprocess", json={"method": "magic"})
    assert r.status_code == 422
    assert "'fusion'" in r.json()["detail"] and "'paper'" in r.json()["detail"]
    r = client.get("/api/recordings/999/knee-angle", params={"method": "magic"})
    assert r.status_code == 422
    for name in estimators.names():  # a known method passes validation (the recording is missing)
        assert client.get("/api/recordings/999/knee-angle", params={"method": name}).status_code == 404
