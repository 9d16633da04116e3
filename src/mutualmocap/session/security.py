"""Session keys and CurveZMQ (issue 6; docs/protocol.md): encryption and authentication
between the hub and its nodes.

``mutualmocap keys --out DIR`` makes a session's keys: the hub's key pair (``hub.key``,
``hub.key_secret``) and the nodes' (``node.key``, ``node.key_secret``), as ZeroMQ certificate
files. The hub and every node of the session get the folder. The hub encrypts both of its
sockets with its secret key, and its authenticator lets in only clients whose public key is in
the folder. A node without the key cannot complete the handshake: it is refused, and the hub
counts and logs that once. Secret files are written readable by their owner only.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

__all__ = ["make_keys", "hub_keys", "node_keys", "AuthLog"]

KEY_NAMES = ("hub", "node")


def make_keys(folder) -> list[Path]:
    """Writes a new session's keys into ``folder`` (created; refused if it holds keys already,
    so that a session's keys are never replaced by accident). Returns the files written."""
    import zmq.auth

    folder = Path(folder)
    existing = [folder / f"{n}.{s}" for n in KEY_NAMES for s in ("key", "key_secret") if (folder / f"{n}.{s}").exists()]
    if existing:
        raise FileExistsError(f"--out: expected a folder without session keys, {existing[0]} exists "
                              "(keys are never overwritten)")
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name in KEY_NAMES:
        public, secret = zmq.auth.create_certificates(str(folder), name)
        os.chmod(secret, 0o600)
        written += [Path(public), Path(secret)]
    return written


def _load(folder, name: str, secret: bool):
    import zmq.auth

    path = Path(folder) / (f"{name}.key_secret" if secret else f"{name}.key")
    if not path.is_file():
        raise FileNotFoundError(f"keys: expected {path.name} in {folder} (made by `mutualmocap keys`), it is not there")
    try:
        return zmq.auth.load_certificate(str(path))
    except ValueError as error:
        raise ValueError(f"keys: {path} is not a ZeroMQ certificate ({error})") from None


def hub_keys(folder) -> tuple[bytes, bytes]:
    """The hub's (public, secret) keys from a session folder."""
    return _load(folder, "hub", True)


def node_keys(folder) -> tuple[bytes, bytes, bytes]:
    """A node's (public, secret, the hub's public) keys from a session folder."""
    public, secret = _load(folder, "node", True)
    hub_public, _ = _load(folder, "hub", False)
    return public, secret, hub_public


class AuthLog:
    """The authenticator's log: a refused handshake is counted (``on_denied``) and logged once
    as a warning; the rest goes to debug."""

    def __init__(self, on_denied, log: logging.Logger):
        self._on_denied = on_denied
        self._log = log

    def debug(self, message, *args):
        text = message % args if args else str(message)
        if text.startswith("DENIED"):
            self._on_denied(text)
        else:
            self._log.debug(text)

    info = debug

    def warning(self, message, *args):
        self._log.warning(message, *args)

    def error(self, message, *args):
        self._log.error(message, *args)

    def exception(self, message, *args):
        self._log.exception(message, *args)
