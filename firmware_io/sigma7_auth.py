"""Keys of an authenticated sigma.7 link: the pre-shared key and the per-session keys.

Authentication is optional (issue 7): it matters once a master's stream leaves the
loopback interface, where anyone on the network could inject a hand motion that the
controller would turn into robot motion. A pre-shared key (PSK) comes from a file or an
environment variable, never from a command line (which `ps` and shell history show).
Each connection mixes a fresh nonce from each side into two session keys, one per
direction, so a frame recorded in one session fails the HMAC in every other one.
The threat model is in docs/security.md; the frame layout in docs/protocols.md.
"""
from __future__ import annotations

import hmac
import os
import secrets
import stat
from dataclasses import dataclass

from firmware_io.sigma7_frames import (
    CRC,
    HEADER,
    HELLO_SIZE,
    MAGIC,
    NONCE_SIZE,
    VERSION,
    FrameType,
    crc32,
    encode_frame,
)

MIN_KEY_BYTES = 32
_LABEL = b"ciac sigma7 v1 "


def load_key(path: str | os.PathLike[str] | None = None, env: str | None = None) -> bytes:
    """The PSK from exactly one of a key file or the name of an environment variable.

    The key is the file's bytes (or the variable's UTF-8 value) without surrounding
    whitespace, at least 32 bytes, e.g. `head -c 32 /dev/urandom | base64 > sigma7.key`.
    A key file that its group or others may read is refused, as ssh refuses one.
    """
    if (path is None) == (env is None):
        raise ValueError("give the sigma.7 key as a file path or an environment variable name, "
                         "exactly one of them")
    if path is not None:
        mode = os.stat(path).st_mode
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise ValueError(f"key file {os.fspath(path)!r} is accessible to group or others "
                             f"(mode {stat.S_IMODE(mode):o}); chmod 600 it")
        with open(path, "rb") as handle:
            key = handle.read().strip()
        source = f"key file {os.fspath(path)!r}"
    else:
        value = os.environ.get(env)
        if value is None:
            raise ValueError(f"environment variable {env!r} holding the sigma.7 key is not set")
        key = value.strip().encode()
        source = f"environment variable {env!r}"
    if len(key) < MIN_KEY_BYTES:
        raise ValueError(f"the sigma.7 key in {source} has {len(key)} bytes; "
                         f"at least {MIN_KEY_BYTES} are needed")
    return key


def new_nonce() -> bytes:
    """A fresh session nonce from the operating system's CSPRNG."""
    return secrets.token_bytes(NONCE_SIZE)


@dataclass(frozen=True)
class SessionKeys:
    """HMAC keys of one connection: `state` signs device -> controller, `force` the way back."""

    state: bytes
    force: bytes


def session_keys(psk: bytes, server_nonce: bytes, client_nonce: bytes) -> SessionKeys:
    """Derive both directions' keys from the PSK and the two nonces of this connection."""
    nonces = server_nonce + client_nonce
    return SessionKeys(
        state=hmac.digest(psk, _LABEL + b"state " + nonces, "sha256"),
        force=hmac.digest(psk, _LABEL + b"force " + nonces, "sha256"),
    )


def encode_hello(nonce: bytes) -> bytes:
    """The HELLO frame that opens an authenticated session (sequence 0, timestamp 0)."""
    if len(nonce) != NONCE_SIZE:
        raise ValueError(f"a session nonce is {NONCE_SIZE} bytes, got {len(nonce)}")
    return encode_frame(FrameType.HELLO, 0, 0.0, nonce)


def decode_hello(frame: bytes) -> bytes | None:
    """The nonce of a HELLO frame of exactly HELLO_SIZE bytes, or None if it is anything else."""
    if len(frame) != HELLO_SIZE or crc32(frame[:-CRC.size]) != CRC.unpack(frame[-CRC.size:])[0]:
        return None
    magic, version, ftype, length, _, _ = HEADER.unpack_from(frame)
    if (magic, version, ftype, length) != (MAGIC, VERSION, FrameType.HELLO, NONCE_SIZE):
        return None
    return bytes(frame[HEADER.size:HEADER.size + NONCE_SIZE])
