"""Secure mode: mutual TLS and access-control rules generated from the roles of the bus.

A secure session speaks ``tls/`` only (its ``tcp/`` endpoints become ``tls/`` ones on the same
address), presents its identity's certificate on both ends of every link, and accepts only peers
whose certificate the mansoc CA signed (mutual TLS; a certificate signed by another CA, or an
expired one, ends the handshake). Every session also enforces zenoh's access control on the
links to its neighbours, the rules generated from the roles (``roles.json``), default deny:

=============  ===========================================================================
runtime        everything under the prefix (it commands the hardware and publishes the run)
proxy-<dev>    publishes ``hw/<dev>/state``, its ``hw/<dev>/alive`` token and the replies of
               ``hw/<dev>/cmd``; subscribes to other devices' state and to the runs' heartbeats
               and liveliness (the lease of :mod:`mansoc.io.proxies.lease`)
monitor        subscribes to and queries ``run/**``; nothing else
=============  ===========================================================================

A rule names what a neighbour of that role may send (ingress) and what it may be sent (egress).
Declarations (subscribers, queryables) flow to everyone: they reveal key names, not data, and a
publisher sends only where a subscriber was declared. Only a ``runtime`` may query
``hw/*/cmd``: a monitor's command is dropped by the first session it reaches, and never gets to
a proxy. zenoh matches certificates by common name, so the rules list the names of each role's
identities as the manifest has them when the session opens; every certificate the CA signed gets
the monitor's rights, so a monitor added during a run can watch it.
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mansoc.errors import ConfigError
from mansoc.io.keys import ROLES, Identity, KeyStore

__all__ = [
    "SecureIdentity",
    "access_control",
    "is_loopback",
    "secure_endpoint",
    "session_config",
    "tls_config",
]

_PUT = ("put", "delete")
_DECLARE = ("declare_subscriber", "declare_queryable", "declare_liveliness_subscriber")


@dataclass(frozen=True)
class SecureIdentity:
    """What a secure session needs: the keys directory, who it is, and every role's names."""

    store: KeyStore
    identity: Identity
    names: dict[str, tuple[str, ...]]

    @classmethod
    def load(cls, root: Path, role: str, name: str | None = None) -> SecureIdentity:
        store = KeyStore(root)
        return cls(store, store.identity(role, name), store.roles())


def _rule(rule_id: str, messages: tuple[str, ...], keys: list[str], flow: str) -> dict[str, Any]:
    return {
        "id": rule_id,
        "messages": list(messages),
        "flows": [flow],
        "permission": "allow",
        "key_exprs": keys,
    }


def access_control(names: dict[str, tuple[str, ...]], prefix: str) -> dict[str, Any]:
    """zenoh's ``access_control`` section for the roles' identities (``names``)."""
    p = prefix
    rules: list[dict[str, Any]] = [
        # Declarations reveal names, not data; every subject may send and receive them.
        _rule("declarations-in", _DECLARE, [f"{p}/**"], "ingress"),
        _rule("declarations-out", _DECLARE, [f"{p}/**"], "egress"),
        # The runtime: everything.
        _rule(
            "runtime-in",
            (*_PUT, "query", "reply", "liveliness_token", "liveliness_query"),
            [f"{p}/**"],
            "ingress",
        ),
        _rule(
            "runtime-out",
            (*_PUT, "query", "reply", "liveliness_token", "liveliness_query"),
            [f"{p}/**"],
            "egress",
        ),
        # Any signed identity (a monitor): the runs, read only.
        _rule("watch-in", ("query", "liveliness_query"), [f"{p}/run/**"], "ingress"),
        _rule("watch-out", (*_PUT, "reply", "liveliness_token"), [f"{p}/run/**"], "egress"),
    ]
    subjects: list[dict[str, Any]] = [{"id": "signed", "link_protocols": ["tls"]}]
    policies: list[dict[str, Any]] = [
        {
            "id": "declarations",
            "rules": ["declarations-in", "declarations-out"],
            "subjects": ["signed"],
        },
        {"id": "watch", "rules": ["watch-in", "watch-out"], "subjects": ["signed"]},
    ]
    if names.get("runtime"):
        subjects.append({"id": "runtime", "cert_common_names": list(names["runtime"])})
        policies.append(
            {"id": "runtime", "rules": ["runtime-in", "runtime-out"], "subjects": ["runtime"]}
        )
    for role in ROLES:
        if not role.startswith("proxy-") or not names.get(role):
            continue
        device = role.removeprefix("proxy-")
        hw = f"{p}/hw/{device}"
        rules += [
            _rule(f"{role}-in", _PUT, [f"{hw}/state"], "ingress"),
            _rule(f"{role}-reply", ("reply",), [f"{hw}/cmd"], "ingress"),
            _rule(f"{role}-token", ("liveliness_token",), [f"{hw}/alive"], "ingress"),
            _rule(
                f"{role}-ask",
                ("liveliness_query",),
                [f"{p}/run/*/alive", f"{p}/hw/*/alive"],
                "ingress",
            ),
            _rule(f"{role}-cmd", ("query",), [f"{hw}/cmd"], "egress"),
            _rule(
                f"{role}-hear",
                _PUT,
                [f"{p}/hw/*/state", f"{p}/run/*/heartbeat"],
                "egress",
            ),
            _rule(
                f"{role}-tokens",
                ("liveliness_token",),
                [f"{p}/run/*/alive", f"{p}/hw/*/alive"],
                "egress",
            ),
        ]
        subjects.append({"id": role, "cert_common_names": list(names[role])})
        policies.append(
            {
                "id": role,
                "rules": [
                    f"{role}-{part}"
                    for part in ("in", "reply", "token", "ask", "cmd", "hear", "tokens")
                ],
                "subjects": [role],
            }
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def tls_config(secure: SecureIdentity) -> dict[str, Any]:
    """zenoh's ``transport/link/tls`` section: this identity on both ends, the CA's peers only."""
    store, name = secure.store, secure.identity.name
    cert, key = str(store.certificate(name)), str(store.private_key(name))
    return {
        "root_ca_certificate": str(store.ca),
        "listen_certificate": cert,
        "listen_private_key": key,
        "connect_certificate": cert,
        "connect_private_key": key,
        "enable_mtls": True,
        "verify_name_on_connect": True,
        "close_link_on_expiration": True,
    }


def secure_endpoint(locator: str) -> str:
    """``locator`` as a TLS endpoint: ``tcp/`` becomes ``tls/``; ``tls/`` stays; others are
    refused (a secure session speaks TLS only)."""
    protocol, _, address = locator.partition("/")
    if protocol in ("tcp", "tls"):
        return f"tls/{address}"
    raise ConfigError(
        f"{locator!r}: a secure bus speaks tls/ (or tcp/, made tls/)", field="--secure"
    )


def is_loopback(locator: str) -> bool:
    """Whether ``locator`` binds to a loopback address only (``localhost`` included)."""
    _, _, address = locator.partition("/")
    host = address.rpartition(":")[0].strip("[]") if ":" in address else address
    host = host.split("#")[0]
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def session_config(secure: SecureIdentity, prefix: str = "mansoc") -> dict[str, Any]:
    """The secure part of a session's zenoh configuration (as :class:`BusConfig` inserts it):
    ``transport/link`` (TLS only, this identity) and ``access_control``. A zenoh router
    (``zenohd``) given the same sections enforces the same rules."""
    return {
        "transport": {"link": {"protocols": ["tls"], "tls": tls_config(secure)}},
        "access_control": access_control(secure.names, prefix),
    }
