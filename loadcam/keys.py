"""``loadcam keys``: the key material of a vehicle's secured ground link.

Generates, with the ``openssl`` command line (it must be installed: ``apt install openssl``):

* ``ca.pem`` / ``ca.key`` — a private certificate authority for this vehicle (EC P-256);
* ``drone.pem`` / ``drone.key`` — the drone's TLS server certificate (CN ``drone.<id>``;
  subject alternative names: ``localhost``, ``127.0.0.1``, ``::1`` and every ``--host``);
* ``ground.pem`` / ``ground.key`` — the ground laptop's client certificate (CN
  ``ground.<id>``) for mutual TLS;
* ``credentials.txt`` — Zenoh's ``usrpwd`` dictionary (one ``user:password`` line per user)
  for the drone, and ``ground.secret`` — the ground user's password;
* ``zenoh-drone.json5`` and ``zenoh-ground.json5`` — Zenoh configs using them, built by
  :mod:`loadcam.bus.security` (TLS, user/password authentication, access control).

Keys are written with mode 0600. Nothing is overwritten unless ``--force`` is given.
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import secrets
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

from loadcam.bus import security
from loadcam.bus.security import KeySet as KeySet  # re-exported: it lives with its user
from loadcam.config import VEHICLE_ID_RE
from loadcam.errors import CliError

GROUND_USER = "ground"
DEFAULT_DAYS = 825
FILES = (
    "ca.pem",
    "ca.key",
    "drone.pem",
    "drone.key",
    "ground.pem",
    "ground.key",
    "credentials.txt",
    "ground.secret",
    "zenoh-drone.json5",
    "zenoh-ground.json5",
)


class KeysError(RuntimeError):
    """Key generation failed; the message says why (openssl missing, files exist...)."""


def openssl_path() -> str:
    path = shutil.which("openssl")
    if path is None:
        raise KeysError("the openssl command is not installed (apt install openssl)")
    return path


def _run(cmd: list[str]) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise KeysError(f"openssl {cmd[1]} failed: {last}")


def _san(hosts: list[str]) -> str:
    items = []
    for h in ["localhost", "127.0.0.1", "::1", *hosts]:
        try:
            ipaddress.ip_address(h)
            entry = f"IP:{h}"
        except ValueError:
            entry = f"DNS:{h}"
        if entry not in items:
            items.append(entry)
    return ",".join(items)


def _leaf(openssl: str, ks: KeySet, name: str, cn: str, ext: str, days: int, work: Path) -> None:
    key, csr, cert = ks.dir / f"{name}.key", work / f"{name}.csr", ks.dir / f"{name}.pem"
    _run(
        [
            openssl,
            "genpkey",
            "-algorithm",
            "EC",
            "-pkeyopt",
            "ec_paramgen_curve:P-256",
            "-out",
            str(key),
        ]
    )
    os.chmod(key, 0o600)
    _run([openssl, "req", "-new", "-key", str(key), "-subj", f"/CN={cn}", "-out", str(csr)])
    extfile = work / f"{name}.ext"
    extfile.write_text(ext, encoding="utf-8")
    _run(
        [
            openssl, "x509", "-req", "-in", str(csr), "-CA", str(ks.ca), "-CAkey", str(ks.dir / "ca.key"),
            "-CAcreateserial", "-CAserial", str(work / "ca.srl"), "-days", str(days),
            "-sha256", "-extfile", str(extfile), "-out", str(cert),
        ]
    )  # fmt: skip


def generate(
    out: Path,
    vehicle_id: str,
    *,
    hosts: list[str] | None = None,
    days: int = DEFAULT_DAYS,
    force: bool = False,
    drone_listen: str = "tls/0.0.0.0:7448",
    ground_connect: str | None = None,
    local_listen: str = "tcp/127.0.0.1:7447",
    ground_dir: str | None = None,
    say: Callable[[str], None] | None = None,
) -> KeySet:
    """Write a CA, the drone's and the ground's certificates, the password dictionary and
    the two Zenoh configs into ``out``; returns their paths. ``say`` hears one progress
    line once the inputs are checked (nothing is said about work that is refused)."""
    if not VEHICLE_ID_RE.match(vehicle_id):
        raise KeysError(f"--vehicle must match [a-z0-9_-]+, got {vehicle_id!r}")
    openssl = openssl_path()
    out.mkdir(parents=True, exist_ok=True)
    existing = [f for f in FILES if (out / f).exists()]
    if existing and not force:
        raise KeysError(f"{out} already holds {', '.join(existing)} (use --force to replace)")
    if say is not None:
        say(f"keys: generating a CA and certificates for vehicle {vehicle_id} with openssl ...")
    ks = KeySet(out, vehicle_id)
    hosts = list(hosts or [])
    with tempfile.TemporaryDirectory(prefix="loadcam-keys-") as tmp:
        work = Path(tmp)
        ca_key = out / "ca.key"
        _run(
            [
                openssl,
                "genpkey",
                "-algorithm",
                "EC",
                "-pkeyopt",
                "ec_paramgen_curve:P-256",
                "-out",
                str(ca_key),
            ]
        )
        os.chmod(ca_key, 0o600)
        _run(
            [
                openssl, "req", "-x509", "-new", "-key", str(ca_key), "-sha256", "-days", str(days),
                "-subj", f"/CN=loadcam CA {vehicle_id}",
                "-addext", "basicConstraints=critical,CA:TRUE",
                "-addext", "keyUsage=critical,keyCertSign,cRLSign",
                "-out", str(ks.ca),
            ]
        )  # fmt: skip
        common = "basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature,keyEncipherment\n"
        _leaf(
            openssl, ks, "drone", ks.drone_cn,
            common + f"extendedKeyUsage=serverAuth,clientAuth\nsubjectAltName={_san([ks.drone_cn, *hosts])}\n",
            days, work,
        )  # fmt: skip
        _leaf(
            openssl, ks, "ground", ks.ground_cn,
            common + f"extendedKeyUsage=clientAuth,serverAuth\nsubjectAltName=DNS:{ks.ground_cn}\n",
            days, work,
        )  # fmt: skip
    password = secrets.token_urlsafe(24)
    ks.credentials.write_text(f"{GROUND_USER}:{password}\n", encoding="utf-8")
    os.chmod(ks.credentials, 0o600)
    ks.ground_secret.write_text(password + "\n", encoding="utf-8")
    os.chmod(ks.ground_secret, 0o600)

    host = hosts[0] if hosts else "127.0.0.1"
    port = drone_listen.rsplit(":", 1)[-1]
    connect = ground_connect or f"tls/{host}:{port}"
    security.write_json5(
        out / "zenoh-drone.json5",
        security.drone_config(ks, ground_listen=drone_listen, local_listen=local_listen),
        header=f"loadcam keys: drone side of vehicle {vehicle_id} (router: local loopback + TLS ground link)",
    )
    ground = security.ground_config(ks, connect=connect)
    if ground_dir:  # where the laptop will keep its copies of the files
        tls = ground["transport"]["link"]["tls"]
        for name, value in tls.items():
            if isinstance(value, str) and value.startswith(str(out.resolve())):
                tls[name] = str(Path(ground_dir) / Path(value).name)
    security.write_json5(
        out / "zenoh-ground.json5",
        ground,
        header=f"loadcam keys: ground laptop side of vehicle {vehicle_id}",
    )
    return ks


# --------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, metavar="DIR", help="folder for the key material")
    parser.add_argument("--vehicle", default="sim1", metavar="ID", help="vehicle id (default sim1)")
    parser.add_argument(
        "--host",
        action="append",
        default=[],
        metavar="NAME_OR_IP",
        help="the drone's address as the ground laptop connects to it (repeatable); "
        "added to the drone certificate's names",
    )
    parser.add_argument(
        "--listen",
        default="tls/0.0.0.0:7448",
        metavar="ENDPOINT",
        help="the drone's TLS ground endpoint (default tls/0.0.0.0:7448)",
    )
    parser.add_argument(
        "--ground-dir",
        metavar="DIR",
        help="folder the ground laptop will keep its files in (paths in zenoh-ground.json5; "
        "default: --out)",
    )
    parser.add_argument("--days", type=int, default=DEFAULT_DAYS, help="certificate lifetime")
    parser.add_argument("--force", action="store_true", help="replace existing files")


def run(args: argparse.Namespace) -> int:

    if not 1 <= args.days <= 36500:
        raise CliError(f"--days must be in 1..36500, got {args.days}")
    out = Path(args.out)
    try:
        ks = generate(
            out,
            args.vehicle,
            hosts=args.host,
            days=args.days,
            force=args.force,
            drone_listen=args.listen,
            ground_dir=args.ground_dir,
            say=lambda line: print(line, flush=True),
        )
    except KeysError as exc:
        raise CliError(str(exc)) from exc
    for name in FILES:
        print(f"  wrote {ks.dir / name}")
    print(
        "copy to the drone: ca.pem drone.pem drone.key credentials.txt zenoh-drone.json5; "
        "to the ground laptop: ca.pem ground.pem ground.key ground.secret zenoh-ground.json5"
    )
    return 0
