"""The secure profile on loopback with real TLS: who may connect, who may
write what. A router from the profile of the Lousã mission runs in this process; every attack
is made with a raw Zenoh client and checked on the receiving side, next to the legitimate
write it must not disturb (a denied message is dropped silently at the router)."""

from __future__ import annotations

import os
import stat
import threading
import time
from pathlib import Path

import pytest
import zenoh

from blackboard import Blackboard, Channel
from blackboard.config import build_config, free_port
from deploy import certs, secure
from deploy.mission_file import load_mission_file
from deploy.plan import plan
from tests.deploy import attacks
from uav_sim.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
MISSION = "sec"


@pytest.fixture(scope="module")
def profile(tmp_path_factory):
    folder = tmp_path_factory.mktemp("certs")
    mf = load_mission_file(REPO / "deploy" / "missions" / "lousa.toml")
    specs = plan(mf, load_scenario(mf.scenario))
    port, pw_port = free_port(), free_port()
    listen, pw_listen = f"tls/127.0.0.1:{port}", f"tls/127.0.0.1:{pw_port}"
    names = secure.principal_names(specs) + ["observer"]
    certs.make_certificates(folder, names, new_ca=True)
    secure.write_profile(
        folder,
        specs,
        router_listen=[listen],
        password_listen=[pw_listen],
        password_users=["observer"],
    )
    other = tmp_path_factory.mktemp("other-ca")
    certs.make_certificates(other, ["dacle"], new_ca=True)
    conf, _ = build_config(
        "router", (), secure.router_listen(folder, listen), secure.config_path(folder, "router")
    )
    router = zenoh.open(conf)
    yield {"folder": folder, "listen": listen, "pw_listen": pw_listen, "other": other}
    router.close()


def board(profile, name: str, node: str | None = None) -> Blackboard:
    return Blackboard.open(
        MISSION,
        node or name,
        mode="client",
        connect=(profile["listen"],),
        config_file=str(secure.config_path(profile["folder"], name)),
    )


class Seen:
    """Every sample and liveliness change under the mission, as a legitimate reader sees them."""

    def __init__(self, session: zenoh.Session) -> None:
        self.samples: list[tuple[str, str, bytes]] = []
        self.tokens: list[tuple[str, str]] = []
        self._lock = threading.Lock()
        p = f"comets/{MISSION}/"
        self._subs = [
            session.declare_subscriber(p + "**", self._on_sample),
            session.liveliness().declare_subscriber(p + "@bb/**", self._on_token, history=True),
        ]

    def _on_sample(self, s: zenoh.Sample) -> None:
        with self._lock:
            self.samples.append((str(s.key_expr), str(s.kind), s.payload.to_bytes()))

    def _on_token(self, s: zenoh.Sample) -> None:
        with self._lock:
            self.tokens.append((str(s.key_expr), str(s.kind)))

    def keys(self, kind: str = "PUT") -> set[str]:
        with self._lock:
            return {k.split("/", 2)[2] for k, kd, _ in self.samples if kind in kd}

    def token_keys(self) -> set[str]:
        with self._lock:
            return {k.split("/", 2)[2] for k, _ in self.tokens}


def wait_for(cond, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return bool(cond())


def test_certificates_chain_to_the_ca_and_keys_are_private(profile):
    from cryptography import x509
    from cryptography.exceptions import InvalidSignature

    folder = profile["folder"]
    ca = x509.load_pem_x509_certificate(certs.ca_certificate(folder).read_bytes())
    other = x509.load_pem_x509_certificate(certs.ca_certificate(profile["other"]).read_bytes())
    passwords = set()
    for name in ["router", "launcher", "dacle", "sim-marvin", "aiip-heliv-ir", "control"]:
        f = certs.node_files(folder, name)
        cert = x509.load_pem_x509_certificate(f.certificate.read_bytes())
        cert.verify_directly_issued_by(ca)
        with pytest.raises((ValueError, InvalidSignature)):
            cert.verify_directly_issued_by(other)
        assert certs.common_name(f.certificate) == name
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        assert "localhost" in san.get_values_for_type(x509.DNSName)
        for path in (f.private_key, f.password_file, secure.config_path(folder, name)):
            assert stat.S_IMODE(os.stat(path).st_mode) == 0o600, path
        passwords.add(f.password)
    assert len(passwords) == 6
    assert stat.S_IMODE(os.stat(folder / "ca.key").st_mode) == 0o600


def test_legitimate_nodes_write_and_read_over_mutual_tls(profile):
    with board(profile, "dacle") as dacle, board(profile, "launcher", "monitor") as mon:
        dacle.write("dacle/alarms/1", {"status": "tentative"}, Channel.CONTROL)
        mon.write("launch/stop", {"stage": "at", "t": 1e9}, Channel.CONTROL)
        assert wait_for(lambda: mon.read("dacle/alarms/1") is not None)
        assert wait_for(lambda: dacle.read("launch/stop") is not None)
        assert mon.read("dacle/alarms/1").writer == "dacle"


@pytest.mark.parametrize(
    "attempt",
    ["no certificate", "wrong password", "plain tcp", "other CA", "no password"],
)
def test_refused_connections(profile, attempt):
    folder, listen = profile["folder"], profile["listen"]
    if attempt == "no certificate":
        conf = attacks.config(folder, "dacle", listen, certificate=False)
    elif attempt == "wrong password":
        conf = attacks.config(folder, "dacle", listen, password="not-the-password")
    elif attempt == "plain tcp":
        conf = attacks.config(folder, "dacle", listen.replace("tls/", "tcp/"))
    elif attempt == "other CA":  # a certificate and CA of another authority, right password
        conf = attacks.config(
            profile["other"], "dacle", listen, password=certs.node_files(folder, "dacle").password
        )
    else:  # the right certificate, no password
        conf = attacks.config(folder, "dacle", listen)
        conf.insert_json5("transport/auth/usrpwd", '{"user": null, "password": null}')
    got = attacks.try_open(conf)
    if isinstance(got, zenoh.Session):
        got.close()
    assert isinstance(got, Exception), f"{attempt}: the router accepted the session"
    # the control: the same helper with the right credentials connects
    ok = attacks.try_open(attacks.config(folder, "dacle", listen))
    assert isinstance(ok, zenoh.Session)
    ok.close()


def test_an_authenticated_uav_writes_only_its_own_slots(profile):
    folder, listen = profile["folder"], profile["listen"]
    with board(profile, "dacle") as dacle, board(profile, "launcher", "monitor") as mon:
        dacle.write("dacle/alarms/7", {"status": "confirmed", "p": 0.97}, Channel.CONTROL)
        assert wait_for(lambda: mon.read("dacle/alarms/7") is not None)
        before = mon.read("dacle/alarms/7")
        seen = Seen(mon.session)
        uav = attacks.try_open(attacks.config(folder, "sim-marvin", listen))
        assert isinstance(uav, zenoh.Session)
        try:
            sent = attacks.uav_attacks(uav, MISSION, alarm_ids=[7])
            uav.put(f"comets/{MISSION}/uav/marvin/pose", b"control")  # its own slot: allowed
            assert wait_for(lambda: "uav/marvin/pose" in seen.keys())
            time.sleep(0.5)
        finally:
            uav.close()
        assert seen.keys() & set(sent) == set(), "a forged write crossed the router"
        assert seen.keys("DELETE") == set(), "another node's delete crossed the router"
        forged_tokens = {"@bb/node/control", "@bb/claim/dacle/1/dacle/alarms/99"}
        assert forged_tokens & seen.token_keys() == set()
        assert not any("aiip-heliv-ir" in k for k in seen.token_keys())
        now = mon.read("dacle/alarms/7")
        assert (now.writer, now.seq, now.value) == (before.writer, before.seq, before.value)
        assert mon.read("dacle/alarms/99") is None and mon.read("uav/heliv/task") is None
        assert dacle.read("launch/stop") is None or dacle.read("launch/stop").writer == "monitor"
        # the control: the slot's own writer may delete it, and the delete arrives
        dacle.session.delete(f"comets/{MISSION}/dacle/alarms/7")
        assert wait_for(lambda: "dacle/alarms/7" in seen.keys("DELETE"))


def test_a_certificate_with_another_nodes_password_writes_nothing(profile):
    """Subjects need the certificate's name and the user name to agree."""
    folder, listen = profile["folder"], profile["listen"]
    dacle_pw = certs.node_files(folder, "dacle").password
    with board(profile, "launcher", "monitor") as mon:
        seen = Seen(mon.session)
        mixed = attacks.try_open(
            attacks.config(folder, "sim-marvin", listen, user="dacle", password=dacle_pw)
        )
        assert isinstance(mixed, zenoh.Session)  # both credentials are valid on their own
        try:
            mixed.put(f"comets/{MISSION}/dacle/alarms/5", attacks.forged_record("dacle", {}))
            mixed.put(f"comets/{MISSION}/uav/marvin/pose", attacks.forged_record("marvin", {}))
            time.sleep(0.5)
        finally:
            mixed.close()
        assert seen.keys() == set()


def test_password_only_user_reads_but_never_writes(profile):
    folder = profile["folder"]
    conf = attacks.config(folder, "observer", profile["pw_listen"], certificate=False)
    with board(profile, "dacle") as dacle:
        seen = Seen(dacle.session)
        obs = attacks.try_open(conf)
        assert isinstance(obs, zenoh.Session), obs
        try:
            got = []
            obs.declare_subscriber(f"comets/{MISSION}/dacle/**", lambda s: got.append(s))
            time.sleep(0.3)
            dacle.write("dacle/alarms/3", {"status": "tentative"}, Channel.CONTROL)
            assert wait_for(lambda: bool(got))
            obs.put(f"comets/{MISSION}/dacle/alarms/4", attacks.forged_record("dacle", {}))
            time.sleep(0.5)
        finally:
            obs.close()
        assert "dacle/alarms/4" not in seen.keys()
    pw = profile["pw_listen"]
    wrong = attacks.config(folder, "observer", pw, certificate=False, password="x")
    assert isinstance(attacks.try_open(wrong), Exception)


def test_a_record_naming_another_writer_than_its_keys_is_refused(profile):
    """Identity bound to the writer name: only sim-marvin's certificate may put on
    ``uav/marvin/…`` (the router's rules), so a record there naming DACLE is forged, even with
    DACLE's incarnation, born and a timestamp claiming DACLE's session."""
    from deploy.node_process import open_board
    from tests.blackboard.helpers import raw_record

    folder, listen = profile["folder"], profile["listen"]
    config = secure.config_path(folder, "dacle")
    with open_board(MISSION, "dacle", connect=listen, config=config) as dacle:
        dacle.watch("uav/marvin/*", lambda r: None)
        uav = attacks.try_open(attacks.config(folder, "sim-marvin", listen))
        assert isinstance(uav, zenoh.Session)
        try:
            time.sleep(0.3)
            stamp = uav.new_timestamp().to_string_rfc3339_lossy().split("/")[0]
            forged_ts = zenoh.Timestamp.parse_rfc3339(f"{stamp}/{dacle.session.zid()}")
            forged = raw_record(
                1.0, writer="dacle", incarnation=dacle._incarnation, born=dacle._born
            )
            key = f"comets/{MISSION}/uav/marvin/"
            uav.put(key + "firesensor", forged, timestamp=forged_ts)
            uav.put(key + "pose", raw_record(2.0, writer="marvin"))  # its own name: accepted
            assert wait_for(lambda: dacle.read("uav/marvin/pose") is not None)
            assert wait_for(lambda: dacle.stats()["rejected"].get("impersonation", 0) >= 1)
        finally:
            uav.close()
        assert dacle.read("uav/marvin/firesensor") is None
    assert (folder / secure.WRITERS_FILE).exists()
