"""The athlete search takes what the coach types literally: '%' and '_' are characters, not wildcards."""

from __future__ import annotations


def test_search_takes_percent_and_underscore_literally(client):
    for name in ("Ann_a", "Anna", "100% fit", "1000 fit"):
        assert client.post("/api/athletes", json={"name": name}).status_code == 201

    def names(q: str) -> list[str]:
        return sorted(a["name"] for a in client.get("/api/athletes", params={"q": q}).json())

    assert names("n_a") == ["Ann_a"]  # as a wildcard, '_' would match "Anna" too
    assert names("0%") == ["100% fit"]  # and '%' "1000 fit"
    assert names("ANN") == ["Ann_a", "Anna"]  # still case-insensitive
