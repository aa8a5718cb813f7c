"""One owner per proxy: the lease's bookkeeping (the processes: tests/io/test_secure_bus.py)."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from mansoc.io.proxies.lease import Lease, run_attachment, run_of


def test_the_first_run_takes_the_lease_and_others_are_denied_naming_it() -> None:
    lease = Lease(ttl_s=2.0)
    assert lease.admit(None, now=0.0) is None  # a one-off command on a free proxy
    assert lease.owner is None
    assert lease.admit("a", now=1.0) is None
    assert lease.owner == "a"
    denial = lease.admit("b", now=1.5)
    assert denial is not None
    assert "'a'" in denial
    assert "'b'" in denial
    assert lease.admit(None, now=1.6) is not None  # a command naming no run is not the owner's
    assert lease.denied == 2
    assert lease.admit("a", now=2.0) is None
    assert lease.state(now=2.0) == {"owner": "a", "denied": 2}
    assert lease.events() == [("taken", "a")]
    assert lease.events() == []


def test_heartbeats_keep_the_lease_and_silence_ends_it() -> None:
    lease = Lease(ttl_s=2.0)
    lease.admit("a", now=0.0)
    for t in (1.5, 3.0, 4.5):
        lease.renew("a", now=t)
        lease.renew("b", now=t)  # another run's heartbeat renews nothing of a's
    assert lease.admit("b", now=6.4) is not None  # 1.9 s after a's last heartbeat
    assert lease.state(now=6.6)["owner"] is None  # 2.1 s: expired
    assert lease.admit("b", now=6.6) is None
    assert lease.owner == "b"
    assert [e for e, _ in lease.events()] == ["taken", "expired", "taken"]


def test_only_the_owner_releases() -> None:
    lease = Lease()
    lease.admit("a", now=0.0)
    assert not lease.release("b")
    assert lease.owner == "a"
    assert lease.release("a", "gone")
    assert lease.owner is None
    assert lease.events()[-1] == ("gone", "a")


@given(st.text(min_size=1, max_size=256))
def test_a_run_id_travels_in_the_attachment(run: str) -> None:
    assert run_of(run_attachment(run)) == run


@given(st.binary(max_size=64))
def test_any_other_attachment_names_no_run_or_a_string(raw: bytes) -> None:
    got = run_of(raw)
    assert got is None or isinstance(got, str)
    assert run_of(None) is None
    assert run_of(b"[1]") is None
    assert run_of(b'{"run": 5}') is None
