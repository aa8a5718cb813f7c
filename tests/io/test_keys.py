"""The keys of a secure bus: a CA, one identity per role, private keys kept private."""

from __future__ import annotations

import datetime as dt
import json
import stat
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from mansoc.errors import ConfigError
from mansoc.io.keys import ROLES, KeyStore, add_identity, init_keys, make_authority
from tests.conftest import CONFIGS


def _cert(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def test_init_makes_a_ca_and_one_identity_per_role(tmp_path: Path) -> None:
    root = tmp_path / "keys"
    made = init_keys(root)
    assert [i.name for i in made] == list(ROLES) == [i.role for i in made]
    store = KeyStore(root)
    ca = _cert(store.ca)
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    for role in ROLES:
        cert = _cert(store.certificate(role))
        cert.verify_directly_issued_by(ca)  # raises unless the CA signed it
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == role
        assert (
            cert.subject.get_attributes_for_oid(NameOID.ORGANIZATIONAL_UNIT_NAME)[0].value == role
        )
        usages = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert set(usages) == {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH}
        alt = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        assert "localhost" in alt.get_values_for_type(x509.DNSName)
        assert {str(a) for a in alt.get_values_for_type(x509.IPAddress)} == {"127.0.0.1", "::1"}
        days = (cert.not_valid_after_utc - cert.not_valid_before_utc).days
        assert days == 365
    assert store.roles()["monitor"] == ("monitor",)


def test_private_keys_are_0600_and_the_directory_0700(tmp_path: Path) -> None:
    root = tmp_path / "keys"
    init_keys(root)
    add_identity(root, "monitor", "alice")
    keys = sorted(root.glob("*.key"))
    assert [k.stem for k in keys] == sorted(["ca", *ROLES, "alice"])
    for key in keys:
        assert stat.S_IMODE(key.stat().st_mode) == 0o600, key
    assert stat.S_IMODE(root.stat().st_mode) == 0o700


def test_existing_keys_are_refused_unless_forced(tmp_path: Path) -> None:
    root = tmp_path / "keys"
    init_keys(root)
    before = (root / "ca.pem").read_bytes()
    with pytest.raises(ConfigError, match="--force"):
        init_keys(root)
    assert (root / "ca.pem").read_bytes() == before
    (root / "runtime.key").chmod(0o644)  # a forced overwrite makes it private again
    init_keys(root, force=True)
    assert (root / "ca.pem").read_bytes() != before
    assert stat.S_IMODE((root / "runtime.key").stat().st_mode) == 0o600
    add_identity(root, "monitor", "alice")
    with pytest.raises(ConfigError, match="exists"):
        add_identity(root, "monitor", "alice")
    add_identity(root, "monitor", "alice", force=True)
    assert KeyStore(root).roles()["monitor"] == ("monitor", "alice")


def test_add_names_the_role_and_hosts_and_checks_its_input(tmp_path: Path) -> None:
    root = tmp_path / "keys"
    init_keys(root)
    alice = add_identity(root, "monitor", "alice", hosts=("lab-pc", "10.0.0.7"), days=30)
    assert alice.role == "monitor"
    cert = _cert(KeyStore(root).certificate("alice"))
    alt = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "lab-pc" in alt.get_values_for_type(x509.DNSName)
    assert "10.0.0.7" in {str(a) for a in alt.get_values_for_type(x509.IPAddress)}
    assert (cert.not_valid_after_utc - cert.not_valid_before_utc).days == 30
    with pytest.raises(ConfigError, match="--role"):
        add_identity(root, "admin", "bob")
    with pytest.raises(ConfigError, match="--name"):
        add_identity(root, "monitor", "../bob")
    with pytest.raises(ConfigError, match="--days"):
        add_identity(root, "monitor", "bob", days=0)
    (root / "ca.key").unlink()  # a machine with the public part only cannot sign
    with pytest.raises(ConfigError, match="authority"):
        add_identity(root, "monitor", "bob")


def test_the_identity_a_process_uses(tmp_path: Path) -> None:
    root = tmp_path / "keys"
    init_keys(root)
    store = KeyStore(root)
    assert store.identity("runtime").name == "runtime"
    add_identity(root, "monitor", "alice")
    assert store.identity("monitor").name == "monitor"  # the one named after its role
    assert store.identity("monitor", "alice").name == "alice"
    with pytest.raises(ConfigError, match="no monitor identity named 'bob'"):
        store.identity("monitor", "bob")
    (root / "monitor.pem").unlink()
    with pytest.raises(ConfigError, match=r"monitor\.pem"):
        store.identity("monitor")
    with pytest.raises(ConfigError, match="mansoc keys init"):
        KeyStore(tmp_path / "nothing").identities()


def test_an_authority_and_a_certificate_can_be_made_for_a_past_window(tmp_path: Path) -> None:
    root = tmp_path / "keys"
    init_keys(root)
    start = dt.datetime.now(dt.UTC) - dt.timedelta(days=10)
    old = add_identity(root, "monitor", "old", days=2, not_before=start)
    assert dt.datetime.fromisoformat(old.not_after) < dt.datetime.now(dt.UTC)
    _, ca = make_authority()
    assert ca.not_valid_before_utc <= dt.datetime.now(dt.UTC) <= ca.not_valid_after_utc


def test_the_keys_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mansoc.cli import main

    root = tmp_path / "lab"
    assert main(["keys", "init", str(root)]) == 0
    assert main(["keys", "init", str(root)]) == 2  # refused: keys exist
    assert "--force" in capsys.readouterr().err
    assert main(["keys", "add", str(root), "--role", "monitor", "--name", "alice"]) == 0
    assert main(["keys", "add", str(root), "--role", "admin"]) == 2
    assert main(["keys", "show", str(root)]) == 0
    shown = capsys.readouterr().out
    assert "alice            monitor" in shown
    assert main(["keys", "config", str(root), "--role", "monitor", "--name", "alice"]) == 0
    config = json.loads(capsys.readouterr().out)
    tls = config["transport"]["link"]["tls"]
    assert tls["enable_mtls"] is True
    assert tls["connect_certificate"] == str(root / "alice.pem")
    assert config["access_control"]["default_permission"] == "deny"


def test_secure_options_are_checked_before_anything_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mansoc.cli import main
    from mansoc.io.bus import free_port

    fig4 = str(CONFIGS / "fig4_single_contact.yaml")
    out = tmp_path / "run"
    empty = tmp_path / "empty"
    empty.mkdir()
    for argv, says in (
        (["run", fig4, "--out", str(out), "--identity", "x"], "--identity is for --secure"),
        (["run", fig4, "--out", str(out), "--secure", str(empty)], "mansoc keys init"),
        (["monitor", "--connect", "tcp/127.0.0.1:7447", "--secure", str(empty)], "roles.json"),
        (["proxy", "hand", "--listen", f"tcp/0.0.0.0:{free_port('0.0.0.0')}"], "--secure"),
    ):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1, err
        assert says in err
    assert not out.exists()  # nothing written
