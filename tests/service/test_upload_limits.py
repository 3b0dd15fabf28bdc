"""An upload form's text fields have a total cap (count and bytes), and what an upload cut short by
a killed server left in incoming/ is removed on the next start."""

from __future__ import annotations

from fastapi.testclient import TestClient

from kneetrack.service.app import create_app

from .conftest import new_session, signed_in


def _multipart(fields: list[tuple[str, str]], boundary: str = "xXx") -> bytes:
    parts = [f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n' for k, v in fields]
    parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="a.csv"\r\n'
                 'Content-Type: text/csv\r\n\r\nt,ax\r\n')
    return ("".join(parts) + f"--{boundary}--\r\n").encode()


def _post(client, sid, body: bytes):
    return client.post(f"/api/sessions/{sid}/recordings", content=body,
                       headers={"Content-Type": "multipart/form-data; boundary=xXx"})


def _incoming(client) -> list:
    d = client.app.state.settings.data_dir / "incoming"
    return list(d.iterdir()) if d.is_dir() else []


def test_too_many_form_fields_is_413_with_a_clear_message(client):
    sid = new_session(client)
    r = _post(client, sid, _multipart([(f"f{i}", "x") for i in range(5000)]))
    assert r.status_code == 413, r.text
    assert "more than 64 text fields" in r.json()["detail"]
    assert _incoming(client) == []  # the partial upload is gone


def test_too_many_form_field_bytes_is_413_with_a_clear_message(client):
    sid = new_session(client)
    r = _post(client, sid, _multipart([(f"f{i}", "y" * 60_000) for i in range(20)]))
    assert r.status_code == 413, r.text
    assert "text fields of the upload form are larger than 256 kB" in r.json()["detail"]
    assert _incoming(client) == []


def test_form_caps_come_from_the_settings(settings_factory):
    with TestClient(create_app(settings_factory(max_form_fields=3))) as c:
        signed_in(c)
        sid = new_session(c)
        assert _post(c, sid, _multipart([("role", "trial"), ("motion", "w"), ("format", "auto")])
                     ).status_code != 413
        assert _post(c, sid, _multipart([("role", "trial"), ("a", "1"), ("b", "2"), ("c", "3")])
                     ).status_code == 413


def test_partial_uploads_left_in_incoming_are_removed_on_start(settings_factory):
    settings = settings_factory()
    stale = settings.data_dir / "incoming" / "0123abcd"
    stale.mkdir(parents=True)
    (stale / "file__walking.csv").write_bytes(b"t,ax\n" * 1000)  # what a killed server left
    (settings.data_dir / "incoming" / "stray.tmp").write_bytes(b"x")
    with TestClient(create_app(settings)) as c:
        signed_in(c)
        assert c.get("/health").status_code == 200
        assert list((settings.data_dir / "incoming").iterdir()) == []


def test_with_a_shared_data_folder_only_abandoned_partial_uploads_are_removed(tmp_path):
    """Several server processes on one data folder (a broker set): one that (re)starts must not delete
    the upload another is receiving; what nobody wrote to for an hour is abandoned."""
    import os
    import time

    from kneetrack.service.storage import SHARED_STAGING_IDLE_S, FileStore

    incoming = tmp_path / "incoming"
    receiving, old_dir, old_file = incoming / "a1", incoming / "b2", incoming / "stray.tmp"
    for d in (receiving, old_dir):
        d.mkdir(parents=True)
        (d / "file__walking.csv").write_bytes(b"t,ax\n" * 100)
    old_file.write_bytes(b"x")
    long_ago = time.time() - SHARED_STAGING_IDLE_S - 60
    for path in (old_dir / "file__walking.csv", old_dir, old_file, receiving):  # receiving: its file is fresh
        os.utime(path, (long_ago, long_ago))
    assert FileStore(tmp_path).clear_staging(SHARED_STAGING_IDLE_S) == 2
    assert sorted(p.name for p in incoming.iterdir()) == ["a1"]
    assert FileStore(tmp_path).clear_staging() == 1  # one process (no broker): all of it, as before
    assert list(incoming.iterdir()) == []
