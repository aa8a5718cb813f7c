"""The keys of a secure bus: a small certificate authority and one certificate per identity.

``mansoc keys init DIR`` makes a CA and an identity for each role of the bus — ``runtime``,
``proxy-arm``, ``proxy-hand`` and ``monitor`` — and ``mansoc keys add DIR --role R --name N``
adds one more. An identity's certificate names it (common name = the identity's name, which
zenoh's access control matches) and its role (organisational unit); the manifest
``roles.json`` lists every identity with its role, so that each process can turn the roles into
access-control rules (:mod:`mansoc.io.secure`) without reading anyone's private key.

The directory::

    ca.pem  ca.key            the authority (ca.key signs; keep it on the machine making keys)
    roles.json                {"identities": [{"name", "role", "not_after"}, ...]}
    <name>.pem  <name>.key    one identity's certificate and private key

Keys are EC P-256; private keys are written with 0600 permissions, created exclusively (an
existing file is refused unless ``force``). Certificates serve both ends of a TLS link
(serverAuth and clientAuth) and name ``localhost``, ``127.0.0.1`` and ``::1`` plus any
``hosts`` given, because a zenoh peer both listens and connects.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from mansoc.errors import ConfigError

__all__ = [
    "CA_NAME",
    "ROLES",
    "Identity",
    "KeyStore",
    "add_identity",
    "init_keys",
    "make_authority",
    "role_of_device",
]

ROLES = ("runtime", "proxy-arm", "proxy-hand", "monitor")
CA_NAME = "mansoc CA"
MANIFEST = "roles.json"
DEFAULT_DAYS = 365
_LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")


def role_of_device(device: str) -> str:
    """The role of a hardware proxy (``arm`` → ``proxy-arm``)."""
    return f"proxy-{device}"


@dataclass(frozen=True)
class Identity:
    """One identity of the manifest: its name (the certificate's common name) and role."""

    name: str
    role: str
    not_after: str  # ISO 8601, UTC


@dataclass(frozen=True)
class KeyStore:
    """A keys directory, as a process of the bus uses it."""

    root: Path

    @property
    def ca(self) -> Path:
        return self.root / "ca.pem"

    def certificate(self, name: str) -> Path:
        return self.root / f"{name}.pem"

    def private_key(self, name: str) -> Path:
        return self.root / f"{name}.key"

    def identities(self) -> tuple[Identity, ...]:
        """The manifest's identities (ConfigError naming the file if it is unreadable)."""
        path = self.root / MANIFEST
        try:
            data = json.loads(path.read_text())
            return tuple(
                Identity(str(i["name"]), str(i["role"]), str(i["not_after"]))
                for i in data["identities"]
            )
        except FileNotFoundError:
            raise ConfigError(
                "no keys here: make them with `mansoc keys init DIR`", path=str(path)
            ) from None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f"not a keys manifest ({exc})", path=str(path)) from None

    def roles(self) -> dict[str, tuple[str, ...]]:
        """The names of each role's identities (the manifest read once)."""
        ids = self.identities()
        return {r: tuple(i.name for i in ids if i.role == r) for r in ROLES}

    def identity(self, role: str, name: str | None = None) -> Identity:
        """The identity a process of ``role`` uses: ``name``, or the one named after the role,
        or the only one of that role. Its certificate, key and the CA must be present."""
        ids = [i for i in self.identities() if i.role == role]
        if name is not None:
            chosen = [i for i in ids if i.name == name]
            if not chosen:
                raise ConfigError(f"no {role} identity named {name!r}", path=str(self.root))
        else:
            chosen = [i for i in ids if i.name == role] or ids
            if len(chosen) != 1:
                what = "none" if not chosen else ", ".join(i.name for i in chosen)
                raise ConfigError(
                    f"which {role} identity? ({what}); add one with `mansoc keys add`"
                    if not chosen
                    else f"several {role} identities ({what}): name one with --identity",
                    path=str(self.root),
                )
        identity = chosen[0]
        for path in (self.ca, self.certificate(identity.name), self.private_key(identity.name)):
            if not path.is_file():
                raise ConfigError(f"missing for the {role} identity", path=str(path))
        return identity


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC).replace(microsecond=0)


def _write(path: Path, data: bytes, *, private: bool, force: bool) -> None:
    """Write ``data`` to ``path``; a private key only ever exists with 0600 permissions."""
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if force else os.O_EXCL)
    try:
        fd = os.open(path, flags, 0o600 if private else 0o644)
    except FileExistsError:
        raise ConfigError("exists: give --force to overwrite", path=str(path)) from None
    with os.fdopen(fd, "wb") as f:
        if private:
            os.fchmod(f.fileno(), 0o600)  # an overwritten file keeps its old mode otherwise
        f.write(data)


def _pem_key(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )


def _pem_cert(cert: x509.Certificate) -> bytes:
    return cert.public_bytes(serialization.Encoding.PEM)


def _usage(*, authority: bool) -> x509.KeyUsage:
    """An authority signs certificates; an identity signs its TLS handshakes."""
    return x509.KeyUsage(
        digital_signature=not authority,
        content_commitment=False,
        key_encipherment=False,
        data_encipherment=False,
        key_agreement=False,
        key_cert_sign=authority,
        crl_sign=authority,
        encipher_only=False,
        decipher_only=False,
    )


def make_authority(
    not_before: dt.datetime | None = None, days: int = 10 * DEFAULT_DAYS
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A new CA: its key and self-signed certificate."""
    key = ec.generate_private_key(ec.SECP256R1())
    start = not_before or _now() - dt.timedelta(minutes=5)
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, CA_NAME)])
    public = key.public_key()
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(public)
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(start + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_usage(authority=True), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(public), critical=False)
        .sign(key, hashes.SHA256())
    )
    return key, cert


def issue(
    ca_key: ec.EllipticCurvePrivateKey,
    ca_cert: x509.Certificate,
    name: str,
    role: str,
    *,
    hosts: Sequence[str] = (),
    not_before: dt.datetime | None = None,
    days: int = DEFAULT_DAYS,
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A key and a certificate for identity ``name`` of ``role``, signed by the CA."""
    key = ec.generate_private_key(ec.SECP256R1())
    start = not_before or _now() - dt.timedelta(minutes=5)
    alt: list[x509.GeneralName] = []
    for host in dict.fromkeys((*_LOOPBACK_NAMES, *hosts)):
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            alt.append(x509.DNSName(host))
    public = key.public_key()
    ca_ski = ca_cert.extensions.get_extension_for_class(x509.SubjectKeyIdentifier).value
    cert = (
        x509.CertificateBuilder()
        .subject_name(
            x509.Name(
                [
                    x509.NameAttribute(NameOID.ORGANIZATION_NAME, "mansoc"),
                    x509.NameAttribute(NameOID.ORGANIZATIONAL_UNIT_NAME, role),
                    x509.NameAttribute(NameOID.COMMON_NAME, name),
                ]
            )
        )
        .issuer_name(ca_cert.subject)
        .public_key(public)
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(start + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_usage(authority=False), critical=True)
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        )
        .add_extension(x509.SubjectAlternativeName(alt), critical=False)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(public), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_subject_key_identifier(ca_ski), critical=False
        )
        .sign(ca_key, hashes.SHA256())
    )
    return key, cert


def _check_name(name: str) -> None:
    if not name or not all(c.isalnum() or c in "-_." for c in name) or name.startswith("."):
        raise ConfigError(
            f"{name!r}: an identity's name is letters, digits, '-', '_' and '.'", field="--name"
        )
    if name == "ca":
        raise ConfigError("'ca' is the authority's own name", field="--name")


def _check_days(days: int) -> None:
    if days < 1:
        raise ConfigError("give at least one day", field="--days")


def _check_role(role: str) -> None:
    if role not in ROLES:
        raise ConfigError(f"{role!r}: the roles are {', '.join(ROLES)}", field="--role")


def _save_manifest(root: Path, identities: Sequence[Identity]) -> None:
    data = {"identities": [i.__dict__ for i in identities]}
    tmp = root / f".{MANIFEST}.tmp"
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    tmp.replace(root / MANIFEST)


def _save_identity(
    root: Path,
    name: str,
    key: ec.EllipticCurvePrivateKey,
    cert: x509.Certificate,
    *,
    force: bool,
) -> Identity:
    store = KeyStore(root)
    _write(store.private_key(name), _pem_key(key), private=True, force=force)
    _write(store.certificate(name), _pem_cert(cert), private=False, force=force)
    role = cert.subject.get_attributes_for_oid(NameOID.ORGANIZATIONAL_UNIT_NAME)[0].value
    return Identity(name, str(role), cert.not_valid_after_utc.isoformat())


def init_keys(
    root: Path, *, force: bool = False, hosts: Sequence[str] = (), days: int = DEFAULT_DAYS
) -> tuple[Identity, ...]:
    """A new CA in ``root`` and one identity per role, named after it."""
    _check_days(days)
    if not force and (root / "ca.pem").exists():
        raise ConfigError("keys exist here: give --force to make new ones", path=str(root))
    try:
        root.mkdir(parents=True, exist_ok=True)
        os.chmod(root, 0o700)
    except OSError as exc:
        raise ConfigError(
            f"cannot make the keys directory: {exc.strerror}", path=str(root)
        ) from None
    ca_key, ca_cert = make_authority()
    _write(root / "ca.key", _pem_key(ca_key), private=True, force=force)
    _write(root / "ca.pem", _pem_cert(ca_cert), private=False, force=force)
    identities = tuple(
        _save_identity(
            root, role, *issue(ca_key, ca_cert, role, role, hosts=hosts, days=days), force=force
        )
        for role in ROLES
    )
    _save_manifest(root, identities)
    return identities


def _authority(root: Path) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    try:
        key = serialization.load_pem_private_key((root / "ca.key").read_bytes(), password=None)
        cert = x509.load_pem_x509_certificate((root / "ca.pem").read_bytes())
    except FileNotFoundError as exc:
        raise ConfigError(
            "the authority is not here (ca.key signs new identities)", path=exc.filename
        ) from None
    except ValueError as exc:
        raise ConfigError(f"not a PEM key or certificate ({exc})", path=str(root)) from None
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise ConfigError("not an EC key", path=str(root / "ca.key"))
    return key, cert


def add_identity(
    root: Path,
    role: str,
    name: str,
    *,
    force: bool = False,
    hosts: Sequence[str] = (),
    days: int = DEFAULT_DAYS,
    not_before: dt.datetime | None = None,
) -> Identity:
    """One more identity, signed by the CA in ``root``, added to the manifest."""
    _check_role(role)
    _check_name(name)
    _check_days(days)
    identities = list(KeyStore(root).identities())
    if any(i.name == name for i in identities) and not force:
        raise ConfigError(f"{name!r} exists: give --force to replace it", path=str(root))
    ca_key, ca_cert = _authority(root)
    key, cert = issue(ca_key, ca_cert, name, role, hosts=hosts, days=days, not_before=not_before)
    identity = _save_identity(root, name, key, cert, force=force)
    _save_manifest(root, [*(i for i in identities if i.name != name), identity])
    return identity
