"""``kneetrack users``: add (password on stdin), list, passwd, remove, on the data dir `serve` uses."""

from __future__ import annotations

import io
import sys

from fastapi.testclient import TestClient

from kneetrack.cli import main
from kneetrack.service.app import create_app
from kneetrack.service.settings import Settings


def _users(monkeypatch, capsys, *argv: str, stdin: str = "") -> tuple[int, str, str]:
    monkeypatch.setattr(sys, "stdin", io.StringIO(stdin))
    rc = main(["users", *argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_users_add_list_passwd_remove(tmp_path, monkeypatch, capsys):
    d = ["--data-dir", str(tmp_path / "data")]
    assert _users(monkeypatch, capsys, "add", "ann", "--role", "admin", "--club", "Harriers", *d,
                  stdin="ann password 1\n")[0] == 0
    assert _users(monkeypatch, capsys, "add", "bo", "--role", "coach", "--club", "Harriers", *d,
                  stdin="bo password 12\n")[0] == 0
    rc, _, err = _users(monkeypatch, capsys, "add", "bo", "--role", "coach", *d, stdin="another pw 1\n")
    assert rc == 1 and "taken" in err
    rc, _, err = _users(monkeypatch, capsys, "add", "cy", "--role", "athlete", "--athlete-id", "99", *d,
                        stdin="cy password 12\n")
    assert rc == 1 and "Athlete 99 does not exist" in err
    rc, _, err = _users(monkeypatch, capsys, "add", "dee", "--role", "coach", *d)
    assert rc == 1 and "stdin" in err
    rc, out, _ = _users(monkeypatch, capsys, "list", *d)
    assert rc == 0 and out.splitlines() == ["ann\tadmin\tHarriers", "bo\tcoach\tHarriers"]

    settings = Settings(data_dir=tmp_path / "data", frontend_dir=tmp_path / "none")
    with TestClient(create_app(settings)) as c:
        r = c.post("/api/auth/login", json={"username": "bo", "password": "bo password 12"})
        assert r.status_code == 200
        token = r.json()["access_token"]
        assert c.get("/api/auth/me").json()["club"]["name"] == "Harriers"
        assert _users(monkeypatch, capsys, "passwd", "bo", *d, stdin="bo new password\n")[0] == 0
        assert c.get("/api/auth/me", headers={"Authorization": f"Bearer {token}"}).status_code == 401
        c.cookies.clear()
        assert c.post("/api/auth/login", json={"username": "bo", "password": "bo new password"}).status_code == 200
    assert _users(monkeypatch, capsys, "remove", "bo", *d)[0] == 0
    rc, out, _ = _users(monkeypatch, capsys, "list", *d)
    assert out.splitlines() == ["ann\tadmin\tHarriers"]
    rc, _, err = _users(monkeypatch, capsys, "remove", "nobody", *d)
    assert rc == 1 and "no user named" in err
