"""TLS for zenoh links that leave the host: a private certificate authority made on first use.

Under the credentials directory (``~/.config/quadgs`` by default) the first ``tls/`` session
makes, with the ``openssl`` command line tool:

- ``tls/ca.pem`` and ``tls/ca.key``: a self-signed authority that only this installation uses;
- ``tls/node.pem`` and ``tls/node.key`` (common name ``quadgs node``): the certificate stations
  and vehicles present, signed by it;
- ``tls/router.pem`` and ``tls/router.key`` (common name ``quadgs router``): the routers'.

TLS is mutual: each side trusts only that authority, so a session talks only to one that holds
a certificate from it (the host name is not checked: the authority is private, and vehicles
and routers move between addresses). The routers' common name is how a router's access control
knows the router it connected to, of which zenoh's user/password tells it nothing. Copy the
whole directory to another host to let it in; the user/password of
:mod:`~quadgs.protocol.links.zenoh_trust` still decides what it may do.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from quadgs.protocol.errors import LinkError

TLS_DIR = "tls"
#: The common name of the routers' certificate (their access control matches it).
ROUTER_CN = "quadgs router"
_LEAVES = {"node": "quadgs node", "router": ROUTER_CN}
#: Validity of the authority and of the node certificate [days].
VALID_DAYS = 3650


def _openssl(*args: str, cwd: Path) -> None:
    if shutil.which("openssl") is None:
        raise LinkError("tls/ endpoints need the openssl command to make certificates")
    done = subprocess.run(["openssl", *args], cwd=cwd, capture_output=True, text=True)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no message"])[-1]
        raise LinkError(f"openssl {args[0]} failed in {cwd}: {last}")


def _make(directory: Path) -> None:
    """Make the authority and the node certificate in a fresh directory, then move it in."""
    staging = directory.with_name(f".{directory.name}.{os.getpid()}")
    staging.mkdir(mode=0o700, parents=True)
    try:
        days = str(VALID_DAYS)
        _openssl(
            "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
            "-keyout", "ca.key", "-out", "ca.pem", "-days", days, "-subj", "/CN=quadgs CA",
            "-addext", "basicConstraints=critical,CA:TRUE",
            "-addext", "keyUsage=critical,keyCertSign,cRLSign",
            cwd=staging,
        )  # fmt: skip
        (staging / "leaf.ext").write_text(
            "basicConstraints=CA:FALSE\n"
            "keyUsage=digitalSignature,keyEncipherment\n"
            "extendedKeyUsage=serverAuth,clientAuth\n"
            "subjectAltName=DNS:localhost,DNS:quadgs,IP:127.0.0.1\n"
        )
        for leaf, common_name in _LEAVES.items():
            _openssl(
                "req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
                "-keyout", f"{leaf}.key", "-out", f"{leaf}.csr", "-subj", f"/CN={common_name}",
                cwd=staging,
            )  # fmt: skip
            _openssl(
                "x509", "-req", "-in", f"{leaf}.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
                "-CAcreateserial", "-out", f"{leaf}.pem", "-days", days, "-extfile", "leaf.ext",
                cwd=staging,
            )  # fmt: skip
            (staging / f"{leaf}.csr").unlink()
        for name in ("leaf.ext", "ca.srl"):
            (staging / name).unlink(missing_ok=True)
        for path in staging.iterdir():
            path.chmod(0o600)
        try:
            staging.rename(directory)
        except OSError:
            if not (directory / "router.pem").exists():  # not another process's finished set
                raise
    finally:
        if staging.exists():
            shutil.rmtree(staging)


def tls_settings(credentials_dir: Path, role: str) -> dict[str, object]:
    """The ``transport/link/tls`` settings of a session, making the certificates if needed.

    Parameters
    ----------
    credentials_dir : Path
        The directory of ``zenoh-users``.
    role : str
        ``"router"`` presents the routers' certificate, any other role the node certificate.
    """
    directory = Path(credentials_dir) / TLS_DIR
    if not (directory / "router.pem").exists():
        _make(directory)
    leaf = "router" if role == "router" else "node"
    certificate, key = str(directory / f"{leaf}.pem"), str(directory / f"{leaf}.key")
    return {
        "root_ca_certificate": str(directory / "ca.pem"),
        "enable_mtls": True,
        "verify_name_on_connect": False,
        "listen_certificate": certificate,
        "listen_private_key": key,
        "connect_certificate": certificate,
        "connect_private_key": key,
    }
