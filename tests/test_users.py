"""Users who own their jobs (issue 23, must show 2): the users file and its hashes, the CLI that
writes it, the ledger's owner column on an old ledger, and live, against a real server, users A
and B and an admin: B cannot read, list, dismiss, open the store of or get a cached copy of A's
private job (404), can read it once A shares it (but not dismiss it: 403), and the admin
dismisses it.
"""

from __future__ import annotations

import base64
import hashlib
import json
import sqlite3
import subprocess
import sys

import httpx
import pytest

from conftest import REPO
from service.config import Settings, SettingsError
from service.ledger import Ledger
from service.users import TOKEN_USER, Directory, UsersFileError, add_user, hash_token, load_users, verify_token

pytestmark = pytest.mark.timeout(300)

SMALL = {"axes": {"F": {"values": [0.5, 1.0]}}, "options": {"transient_periods": 1, "periods": 3, "warmup_periods": 0}}


def test_a_hash_is_salted_scrypt_and_verifies_only_its_token():
    salt = bytes(range(16))
    stored = hash_token("the-token", salt=salt)
    scheme, n, r, p, salt_b64, digest_b64 = stored.split("$")
    # derived independently: hashlib's scrypt of the token with the salt the entry names
    assert (scheme, n, r, p) == ("scrypt", "16384", "8", "1") and base64.b64decode(salt_b64) == salt
    assert base64.b64decode(digest_b64) == hashlib.scrypt(b"the-token", salt=salt, n=16384, r=8, p=1, dklen=32)
    assert "the-token" not in stored
    assert verify_token("the-token", stored) and not verify_token("the-tokem", stored)
    assert hash_token("the-token") != hash_token("the-token")  # a fresh salt each time
    assert not verify_token("x", "scrypt$1$2$3$not-base64!$") and not verify_token("x", "md5$abc")


def test_add_user_writes_only_the_hash_and_a_rotated_token_stops_working(tmp_path):
    path = tmp_path / "users.json"
    alice = add_user(path, "alice")
    boss = add_user(path, "boss", admin=True)
    text = path.read_text()
    assert alice not in text and boss not in text
    assert oct(path.stat().st_mode & 0o777) == "0o600"
    entries = {e.user.name: e for e in load_users(path)}
    assert set(entries) == {"alice", "boss"} and entries["boss"].user.admin and not entries["alice"].user.admin
    assert verify_token(alice, entries["alice"].token_hash)
    with pytest.raises(UsersFileError, match="a user already"):
        add_user(path, "alice")
    for bad in ("all", "me", "admin", "", "has space", "-dash-first"):
        with pytest.raises(UsersFileError, match="name"):
            add_user(path, bad)

    directory = Directory(path, token="single-token-value")
    assert directory.authenticate(alice).name == "alice" and directory.authenticate(boss).admin
    assert directory.authenticate("single-token-value") == TOKEN_USER
    assert directory.authenticate("wrong") is None and directory.authenticate("") is None
    assert directory.remembers(alice.encode()) and directory.remembers(b"wrong")
    new = add_user(path, "alice", replace=True)  # the file changes: what was remembered is forgotten
    assert directory.authenticate(alice) is None and directory.authenticate(new).name == "alice"


@pytest.mark.parametrize("content, reason", [
    ("not json", "is not JSON"),
    ('{"people": []}', 'must be a JSON object {"users": [...]}'),
    ('{"users": [{"name": "a b", "token_hash": "scrypt$1$2$3$4$5"}]}', "users[0].name: must be"),
    ('{"users": [{"name": "a", "token_hash": "plain-token"}]}', "users[0].token_hash: must be a hash"),
    ('{"users": [{"name": "a", "token_hash": "scrypt$1$2$3$4$5", "admin": "yes"}]}', "users[0].admin"),
    ('{"users": [{"name": "a", "token_hash": "scrypt$1$2$3$4$5"}, {"name": "a", "token_hash": "scrypt$1$2$3$4$5"}]}',
     "users[1].name: 'a' is there twice"),
])
def test_a_bad_users_file_is_a_setting_error_naming_what_is_wrong(tmp_path, content, reason):
    path = tmp_path / "users.json"
    path.write_text(content)
    with pytest.raises(SettingsError) as refused:
        Settings.from_env({"RAYDUFF_USERS_FILE": str(path)})
    assert str(refused.value).startswith("users_file: ") and reason in str(refused.value)
    with pytest.raises(SettingsError, match="users_file: no such file"):
        Settings.from_env({"RAYDUFF_USERS_FILE": str(tmp_path / "missing.json")})
    with pytest.raises(SettingsError, match="job_visibility: must be one of private, lab"):
        Settings.from_env({"RAYDUFF_JOB_VISIBILITY": "public"})


def test_cli_users_add_prints_the_token_once(tmp_path):
    path = tmp_path / "users.json"
    run = subprocess.run([sys.executable, "-m", "rayduff.cli", "users", "add", "carol", "--admin", "--file", str(path)],
                         cwd=REPO, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    token = run.stdout.strip()
    assert len(token) == 43 and token not in run.stderr and token not in path.read_text()
    assert Directory(path).authenticate(token).name == "carol"
    again = subprocess.run([sys.executable, "-m", "rayduff.cli", "users", "add", "carol", "--file", str(path)],
                           cwd=REPO, capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "already" in again.stderr


def test_an_old_ledger_gains_owner_and_shared(tmp_path):
    path = tmp_path / "ledger.sqlite"
    with sqlite3.connect(path) as c:  # a ledger of before owners (its first columns only)
        c.execute("CREATE TABLE jobs (seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT NOT NULL UNIQUE, kind TEXT NOT NULL, "
                  "status TEXT NOT NULL, spec TEXT NOT NULL, n_chunks INTEGER NOT NULL, planned INTEGER NOT NULL DEFAULT 0, "
                  "message TEXT, created TEXT NOT NULL, started TEXT, finished TEXT, updated TEXT NOT NULL)")
        c.execute("INSERT INTO jobs (id, kind, status, spec, n_chunks, created, updated) "
                  "VALUES ('a' , 'lyapunov', 'successful', '{}', 1, '2024-01-01T00:00:00.000Z', '2024-01-01T00:00:00.000Z')")
    ledger = Ledger(path)
    old = ledger.get("a")
    assert old.owner is None and old.shared is False
    ledger.create("b", "lyapunov", {}, 1, owner="alice")
    assert ledger.get("b").owner == "alice"
    # an admin's own jobs include those of no owner; a user's do not
    assert [j.id for j in ledger.list(owner="boss", or_unowned=True)[0]] == ["a"]
    assert [j.id for j in ledger.list(owner="alice")[0]] == ["b"]
    assert ledger.list(reader="bob")[1] == 0
    ledger.set_shared("b", True)
    assert [j.id for j in ledger.list(reader="bob")[0]] == ["b"]


# ---------------------------------------------------------------------- live: A, B and an admin
def _as(server, token):
    return httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {token}"}, timeout=60)


def test_users_own_their_jobs(server_factory, tmp_path):
    users = tmp_path / "users.json"
    tokens = {name: add_user(users, name, admin=name == "boss") for name in ("alice", "bob", "boss")}
    server = server_factory(env={"RAYDUFF_USERS_FILE": str(users)}, workers=1)
    a, b, admin = (_as(server, tokens[n]) for n in ("alice", "bob", "boss"))

    r = a.post("/processes/lyapunov/execution", json={"inputs": SMALL})
    assert r.status_code == 201, r.text
    job = r.json()["jobID"]
    assert r.json()["owner"] == "alice" and r.json()["shared"] is False
    info = a.get(f"/jobs/{job}", params={"wait": 60}).json()  # (conftest's wait_job sends no token)
    assert info["status"] == "successful", info
    paths = [f"/jobs/{job}", f"/jobs/{job}/results", f"/jobs/{job}/zarr", f"/jobs/{job}/zarr/zarr.json",
             f"/jobs/{job}/zarr/F/c/0", f"/jobs/{job}/result.nc", f"/jobs/{job}/plot.png", f"/jobs/{job}/sharing"]
    for path in paths:
        assert a.get(path).status_code == 200, path

    # B: every way to A's private job is a 404, said as of a job that is not there
    absent = b.get("/jobs/" + "0" * 32).json()
    for path in paths:
        r = b.get(path)
        assert r.status_code == 404, (path, r.status_code)
    refused = b.get(f"/jobs/{job}").json()
    assert refused["type"] == absent["type"] and refused["detail"] == absent["detail"].replace("0" * 32, job)
    assert b.head(f"/jobs/{job}/zarr").status_code == 404
    assert b.delete(f"/jobs/{job}").status_code == 404
    assert b.put(f"/jobs/{job}/sharing", json={"shared": True}).status_code == 404
    for query in ("", "?owner=all", "?owner=alice"):
        assert job not in {j["jobID"] for j in b.get("/jobs" + query).json()["jobs"]}, query
    # nor a cached copy: B's identical request is computed afresh, and is B's
    mine = b.post("/processes/lyapunov/execution", json={"inputs": SMALL}).json()
    assert "servedFrom" not in mine and mine["owner"] == "bob" and mine["status"] != "successful"
    assert b.get(f"/jobs/{mine['jobID']}/plot.png", params={"overlay": job}).status_code == 404
    assert b.delete(f"/jobs/{mine['jobID']}").json()["status"] == "dismissed"  # B dismisses B's own
    # an admin sees it in the list of every job (not in the admin's own), A in A's own
    assert job in {j["jobID"] for j in admin.get("/jobs?owner=all").json()["jobs"]}
    assert job not in {j["jobID"] for j in admin.get("/jobs").json()["jobs"]}
    assert [j["jobID"] for j in a.get("/jobs").json()["jobs"]] == [job]
    bad = b.get("/jobs", params={"owner": "no body"})
    assert bad.status_code == 422 and bad.json()["field"] == "owner"

    # A shares it: B reads it (status, store, list, a cached copy), and still may not dismiss it
    shared = a.put(f"/jobs/{job}/sharing", json={"shared": True})
    assert shared.status_code == 200 and shared.json() == {"jobID": job, "owner": "alice", "shared": True}
    for path in paths:
        assert b.get(path).status_code == 200, path
    assert job in {j["jobID"] for j in b.get("/jobs?owner=all").json()["jobs"]}
    assert job in {j["jobID"] for j in b.get("/jobs?owner=alice").json()["jobs"]}
    copy = b.post("/processes/lyapunov/execution", json={"inputs": SMALL}).json()
    assert copy["servedFrom"] == job and copy["status"] == "successful" and copy["owner"] == "bob"
    assert copy["shared"] is False  # B's copy is B's, private
    forbidden = b.delete(f"/jobs/{job}")
    assert forbidden.status_code == 403 and forbidden.json()["type"] == "urn:rayduff:problem:forbidden"
    assert b.put(f"/jobs/{job}/sharing", json={"shared": False}).status_code == 403
    bad = a.put(f"/jobs/{job}/sharing", json={"shared": "perhaps"})
    assert bad.status_code == 422 and bad.json()["field"] == "shared"

    # the admin dismisses it
    assert admin.delete(f"/jobs/{job}").json()["status"] == "dismissed"
    assert a.get(f"/jobs/{job}").json()["status"] == "dismissed"
    for client in (a, b, admin):
        client.close()
    assert all(t not in server.log_text() for t in tokens.values())


def test_lab_visibility_lets_everyone_read_but_not_dismiss(server_factory, tmp_path):
    users = tmp_path / "users.json"
    tokens = {name: add_user(users, name) for name in ("alice", "bob")}
    server = server_factory(env={"RAYDUFF_USERS_FILE": str(users), "RAYDUFF_JOB_VISIBILITY": "lab"}, workers=1)
    a, b = _as(server, tokens["alice"]), _as(server, tokens["bob"])
    job = a.post("/processes/lyapunov/execution", json={"inputs": SMALL}).json()["jobID"]
    assert b.get(f"/jobs/{job}").status_code == 200
    assert job in {j["jobID"] for j in b.get("/jobs?owner=all").json()["jobs"]}
    assert job not in {j["jobID"] for j in b.get("/jobs").json()["jobs"]}  # not B's own
    assert b.delete(f"/jobs/{job}").status_code == 403
    assert a.delete(f"/jobs/{job}").json()["status"] == "dismissed"
    a.close()
    b.close()
    assert json.loads(users.read_text())["users"][0]["name"] == "alice"
