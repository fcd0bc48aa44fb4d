"""Signing keys from passphrases, derived exactly as MAVProxy derives them.

MAVProxy's signing module (``MAVProxy/modules/mavproxy_signing.py``, ``SigningModule.passphrase_to_key``,
MAVProxy 1.8.75) turns the passphrase of ``signing key PASSPHRASE`` / ``signing setup PASSPHRASE``
into the 32-byte MAVLink 2 secret key as the SHA-256 digest of the passphrase encoded as ASCII,
with no salt and no iterations. ``cmd_signing_key`` takes ``args[0]``: MAVProxy's command line is
split at whitespace, so only a single word can be a MAVProxy passphrase. Its ``signing.keys`` file
("device passphrase" lines, ``find_signing_passphrase``) holds one word per device as well.

:func:`passphrase_key` does the same (and refuses what MAVProxy could not use), so that
``lavlink keygen --passphrase`` writes the key that MAVProxy, the bridge and ``lavlink threat`` share.

An unsalted hash is fast to guess: anyone who records one signed frame can test passphrases
offline. A passphrase is only as good as its length and randomness (:data:`MIN_GOOD_LENGTH`).
"""

from __future__ import annotations

import hashlib

from lavlink.mavlink.signing import KEY_BYTES

MIN_GOOD_LENGTH = 20     # characters; shorter ones are accepted with a warning


class PassphraseError(ValueError):
    """A passphrase MAVProxy could not use (empty, not ASCII, containing whitespace)."""


def check_passphrase(passphrase: str) -> None:
    if not passphrase:
        raise PassphraseError("the passphrase is empty")
    if not passphrase.isascii():
        raise PassphraseError("the passphrase must be ASCII (MAVProxy encodes it as ASCII)")
    if any(c.isspace() for c in passphrase) or not passphrase.isprintable():
        raise PassphraseError("the passphrase must be one word of printable characters (MAVProxy's "
                              "`signing key` takes the first word only)")


def passphrase_key(passphrase: str) -> bytes:
    """The 32-byte signing key of ``passphrase``: SHA-256 of its ASCII bytes, as MAVProxy does."""
    check_passphrase(passphrase)
    key = hashlib.sha256(passphrase.encode("ascii")).digest()
    assert len(key) == KEY_BYTES
    return key


def weak(passphrase: str) -> bool:
    return len(passphrase) < MIN_GOOD_LENGTH


