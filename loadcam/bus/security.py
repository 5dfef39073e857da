"""The secured ground link: a Zenoh *gateway* on the drone with TLS, user/password
authentication and access control, built from the config's ``security`` section and the
files ``loadcam keys`` writes (the ``loadcam gateway`` command is :mod:`loadcam.gateway`).

Layout (what was verified against Zenoh 1.10 in ``tests/test_deploy_security.py``):

* The drone's own processes (``track``, ``control``) talk plain TCP on loopback
  (``bus.listen``, e.g. ``tcp/127.0.0.1:7447``), unauthenticated. Zenoh's ``usrpwd``
  authentication is a property of the whole *session*, not of one endpoint: a session with
  a password dictionary refuses every unauthenticated link, loopback included. So the
  secured endpoint lives in a separate session: this gateway.
* The gateway is a Zenoh **router**. It listens only on the TLS ground endpoint
  (``security.ground_listen``, mutual TLS with the vehicle's CA) and *connects out* to the
  local loopback bus; gossip autoconnect to peers makes it reach every local process, so
  the ground laptop's ``config/detect`` put reaches the tracker and its ``control/mode`` put
  the controller whichever local process the gateway met first.
* The ground laptop is a Zenoh **client** of the gateway (a client neither listens nor
  autoconnects to gossiped locators, so it cannot bypass the gateway), authenticated by its
  client certificate and by user name and password (``transport/auth/usrpwd``).
* Access control on the gateway (``default_permission: deny``) tells the two kinds of link
  apart by **link protocol** (ACL subject ``link_protocols``): ``tcp`` on interface ``lo``
  is local and may do anything; ``tls`` with the ground user name may only subscribe to
  telemetry (``load``, ``status``, ``preview``, ``control/state``, ``vehicle/attitude``),
  put ``config/detect`` and ``control/mode``, and query ``config/detect``. The interface
  alone cannot tell them apart: a TLS link from a laptop on the same host also arrives on
  ``lo`` (the tests do exactly that).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from loadcam.config import Config, ConfigError

TELEMETRY = ("load", "status", "preview", "control/state", "vehicle/attitude")
GROUND_PUTS = ("config/detect", "control/mode")
GROUND_QUERIES = ("config/detect",)
ALL_MESSAGES = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)
# A router connects out to the peers it hears of (gossip), so it meets every local process.
_GATEWAY_AUTOCONNECT = {"router": ["peer"], "peer": ["router", "peer"]}


@dataclass(frozen=True)
class KeySet:
    """Paths of one vehicle's generated key material."""

    dir: Path
    vehicle_id: str

    @property
    def ca(self) -> Path:
        return self.dir / "ca.pem"

    @property
    def drone_cert(self) -> Path:
        return self.dir / "drone.pem"

    @property
    def drone_key(self) -> Path:
        return self.dir / "drone.key"

    @property
    def ground_cert(self) -> Path:
        return self.dir / "ground.pem"

    @property
    def ground_key(self) -> Path:
        return self.dir / "ground.key"

    @property
    def credentials(self) -> Path:
        return self.dir / "credentials.txt"

    @property
    def ground_secret(self) -> Path:
        return self.dir / "ground.secret"

    def ground_password(self) -> str:
        return self.ground_secret.read_text(encoding="utf-8").strip()

    @property
    def drone_cn(self) -> str:
        return f"drone.{self.vehicle_id}"

    @property
    def ground_cn(self) -> str:
        return f"ground.{self.vehicle_id}"


class SecurityError(ConfigError):
    """The secured link cannot be set up as configured (missing key file, bad endpoint...)."""


def access_control(vehicle_id: str, ground_user: str = "ground") -> dict[str, Any]:
    """The gateway's ACL: local TCP on ``lo`` may do anything; the authenticated TLS ground
    user may subscribe to telemetry, put ``config/detect``/``control/mode`` and query
    ``config/detect``; everything else is denied."""
    own = f"loadcam/{vehicle_id}/"
    # Telemetry keys as ``loadcam/*/topic``: the gateway carries one vehicle anyway.
    telemetry = [f"loadcam/*/{t}" for t in TELEMETRY]
    puts = [own + t for t in GROUND_PUTS]
    queries = [own + t for t in GROUND_QUERIES]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [
            {
                "id": "local-everything",
                "permission": "allow",
                "flows": ["ingress", "egress"],
                "messages": list(ALL_MESSAGES),
                "key_exprs": ["**"],
            },
            {
                # Declaring a subscriber is allowed on any loadcam key (the monitor
                # subscribes to loadcam/*/**); what reaches the ground is decided by the
                # egress put rule below: telemetry only.
                "id": "ground-subscribe",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["declare_subscriber"],
                "key_exprs": ["loadcam/**"],
            },
            {
                "id": "telemetry-to-ground",
                "permission": "allow",
                "flows": ["egress"],
                "messages": ["put"],
                "key_exprs": telemetry,
            },
            {
                "id": "ground-puts",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["put"],
                "key_exprs": puts,
            },
            {
                "id": "ground-queries",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["query"],
                "key_exprs": queries,
            },
            {
                # Replies to the ground's queries, and the declarations that tell the
                # ground where its puts and queries go.
                "id": "ground-replies-and-routes",
                "permission": "allow",
                "flows": ["egress"],
                "messages": ["reply", "declare_queryable", "declare_subscriber"],
                "key_exprs": sorted({*puts, *queries}),
            },
        ],
        "subjects": [
            {"id": "local", "link_protocols": ["tcp"], "interfaces": ["lo"]},
            {"id": "ground", "link_protocols": ["tls"], "usernames": [ground_user]},
        ],
        "policies": [
            {"rules": ["local-everything"], "subjects": ["local"]},
            {
                "rules": [
                    "ground-subscribe",
                    "telemetry-to-ground",
                    "ground-puts",
                    "ground-queries",
                    "ground-replies-and-routes",
                ],
                "subjects": ["ground"],
            },
        ],
    }


def _require(path: Path, what: str) -> str:
    if not path.is_file():
        raise SecurityError(f"{what} {path} does not exist (run `loadcam keys --out DIR`)")
    return str(path.resolve())


def drone_config(
    ks: Any,
    *,
    ground_listen: str = "tls/0.0.0.0:7448",
    local_listen: str | Sequence[str] = "tcp/127.0.0.1:7447",
    ground_user: str = "ground",
    mtls: bool = True,
) -> dict[str, Any]:
    """The gateway's Zenoh config (plain data) for the key set ``ks``."""
    local = [local_listen] if isinstance(local_listen, str) else list(local_listen)
    for ep in local:
        if not ep.startswith("tcp/"):
            raise SecurityError(
                f"the local bus endpoint must be tcp/HOST:PORT on loopback, got {ep!r}"
            )
    if not ground_listen.startswith("tls/"):
        raise SecurityError(
            f"security.ground_listen must be a tls/HOST:PORT endpoint, got {ground_listen!r}"
        )
    tls: dict[str, Any] = {
        "root_ca_certificate": _require(ks.ca, "CA certificate"),
        "listen_private_key": _require(ks.drone_key, "drone key"),
        "listen_certificate": _require(ks.drone_cert, "drone certificate"),
        "enable_mtls": bool(mtls),
    }
    return {
        "mode": "router",
        "listen": {"endpoints": [ground_listen]},
        "connect": {"endpoints": local},
        "scouting": {
            "multicast": {"enabled": False},
            "gossip": {"autoconnect": _GATEWAY_AUTOCONNECT},
        },
        "transport": {
            "link": {"tls": tls},
            "auth": {
                "usrpwd": {"dictionary_file": _require(ks.credentials, "password dictionary")}
            },
        },
        "access_control": access_control(ks.vehicle_id, ground_user),
    }


def ground_config(
    ks: Any, *, connect: str, user: str = "ground", password: str | None = None, mtls: bool = True
) -> dict[str, Any]:
    """The ground laptop's Zenoh config: a client of the drone's gateway over TLS."""
    tls: dict[str, Any] = {"root_ca_certificate": _require(ks.ca, "CA certificate")}
    if mtls:
        tls.update(
            connect_private_key=_require(ks.ground_key, "ground key"),
            connect_certificate=_require(ks.ground_cert, "ground certificate"),
            enable_mtls=True,
        )
    pwd = password if password is not None else ks.ground_password()
    return {
        "mode": "client",
        "connect": {"endpoints": [connect]},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"tls": tls}, "auth": {"usrpwd": {"user": user, "password": pwd}}},
    }


def write_json5(path: Path, data: dict[str, Any], *, header: str = "") -> None:
    """Write a Zenoh config file (JSON is valid JSON5; the header becomes a comment)."""
    text = (
        "".join(f"// {line}\n" for line in header.splitlines()) + json.dumps(data, indent=2) + "\n"
    )
    path.write_text(text, encoding="utf-8")


def zenoh_config(data: dict[str, Any]) -> Any:
    """A ``zenoh.Config`` from plain data (each top-level key inserted as JSON5)."""
    import zenoh

    conf = zenoh.Config()
    for k, v in data.items():
        try:
            conf.insert_json5(k, json.dumps(v))
        except zenoh.ZError as exc:
            raise SecurityError(
                f"Zenoh refused config key {k!r}: {str(exc).splitlines()[0][:200]}"
            ) from exc
    return conf


def gateway_data(cfg: Config) -> dict[str, Any]:
    """The gateway's Zenoh config from a vehicle config (``security`` + ``bus.listen``)."""
    sec = cfg.security
    if not sec.keys_dir:
        raise SecurityError(
            "security.keys_dir is empty: point it at the folder `loadcam keys` wrote"
        )
    ks = KeySet(Path(sec.keys_dir), cfg.vehicle.id)
    return drone_config(
        ks,
        ground_listen=sec.ground_listen,
        local_listen=list(cfg.bus.listen),
        ground_user=sec.ground_user,
        mtls=sec.mtls,
    )


def open_gateway(cfg: Config) -> Any:
    """Open the drone's gateway router session (TLS ground endpoint + local loopback bus)."""
    import zenoh

    conf = zenoh_config(gateway_data(cfg))
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        raise SecurityError(
            f"cannot open the ground gateway: {str(exc).splitlines()[0][:200]}"
        ) from exc
