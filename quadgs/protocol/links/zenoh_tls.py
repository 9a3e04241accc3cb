"""TLS for zenoh links that leave the host: a private certificate authority made on first use.

Under the credentials directory (``~/.config/quadgs`` by default) the first ``tls/`` session
makes, with the ``openssl`` command line tool:

- ``tls/ca.pem`` and ``tls/ca.key``: a self-signed authority that only this installation uses;
- ``tls/node.pem`` and ``tls/node.key``: the certificate every listening session presents,
  signed by it.

A connecting session trusts only that authority, so it talks only to a listener that holds a
certificate from it (the host name is not checked: the authority is private, and vehicles and
routers move between addresses). Copy the whole directory to another host to let it in; the
user/password of :mod:`~quadgs.protocol.links.zenoh_trust` still decides what it may do.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from quadgs.protocol.errors import LinkError

TLS_DIR = "tls"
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
        _openssl(
            "req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
            "-keyout", "node.key", "-out", "node.csr", "-subj", "/CN=quadgs node",
            cwd=staging,
        )  # fmt: skip
        (staging / "node.ext").write_text(
            "basicConstraints=CA:FALSE\n"
            "keyUsage=digitalSignature,keyEncipherment\n"
            "extendedKeyUsage=serverAuth,clientAuth\n"
            "subjectAltName=DNS:localhost,DNS:quadgs,IP:127.0.0.1\n"
        )
        _openssl(
            "x509", "-req", "-in", "node.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
            "-CAcreateserial", "-out", "node.pem", "-days", days, "-extfile", "node.ext",
            cwd=staging,
        )  # fmt: skip
        for name in ("node.csr", "node.ext", "ca.srl"):
            (staging / name).unlink(missing_ok=True)
        for path in staging.iterdir():
            path.chmod(0o600)
        try:
            staging.rename(directory)
        except OSError:
            if not (directory / "node.pem").exists():  # not another process's finished set
                raise
    finally:
        if staging.exists():
            shutil.rmtree(staging)


def tls_settings(credentials_dir: Path, listening: bool) -> dict[str, object]:
    """The ``transport/link/tls`` settings of a session, making the certificates if needed.

    Parameters
    ----------
    credentials_dir : Path
        The directory of ``zenoh-users``.
    listening : bool
        Whether the session listens (it then presents the node certificate).
    """
    directory = Path(credentials_dir) / TLS_DIR
    if not (directory / "node.pem").exists():
        _make(directory)
    settings: dict[str, object] = {
        "root_ca_certificate": str(directory / "ca.pem"),
        "verify_name_on_connect": False,
    }
    if listening:
        settings["listen_certificate"] = str(directory / "node.pem")
        settings["listen_private_key"] = str(directory / "node.key")
    return settings
