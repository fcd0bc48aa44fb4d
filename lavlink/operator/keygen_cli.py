"""``lavlink keygen FILE``: a MAVLink 2 signing key for the listen link.

It writes 32 random bytes, mode 0600, and refuses to overwrite an existing file unless ``--force``:
replacing a key locks out every peer that still holds the old one. ``--passphrase`` derives the key
from a passphrase as MAVProxy's ``signing key PASSPHRASE`` does (:mod:`lavlink.operator.keys`).

``lavlink keygen --passphrase bridge.key`` reads the passphrase (from the terminal, or one line of
stdin) and writes ``bridge.key``: with a single word after ``--passphrase`` and no other, that word
is the file, never the passphrase (a passphrase on the command line stays in the shell history;
``--passphrase WORD FILE`` still takes one).
"""

from __future__ import annotations

import argparse
import getpass
import sys
from pathlib import Path
from typing import Any

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2


def add_keygen_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``keygen`` on the ``lavlink`` sub-parsers."""
    k = subparsers.add_parser(
        "keygen", help="create a MAVLink 2 signing key file (32 random bytes, mode 0600)",
        description="Create a MAVLink 2 signing key file (mode 0600) for the bridge's listen link: 32 random "
                    "bytes, or (--passphrase) the key MAVProxy's `signing key WORD` derives from a passphrase.",
        epilog="examples:\n  lavlink keygen bridge.key\n"
               "  lavlink keygen --passphrase bridge.key     # asks for the word (or reads one line of stdin)",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    k.add_argument("file", type=Path, nargs="?", default=None, metavar="FILE", help="the key file to write")
    k.add_argument("--force", action="store_true", help="replace an existing key file")
    # the key MAVProxy's `signing key PASSPHRASE` uses (lavlink.operator.keys)
    k.add_argument("--passphrase", nargs="?", const="", default=None, metavar="WORD",
                   help="derive the key from a passphrase as MAVProxy does (SHA-256 of the ASCII word); "
                        "the word is read from the terminal or from one line of stdin")
    k.set_defaults(func=run_keygen)
    return k


def _file_and_word(args: argparse.Namespace) -> int | None:
    """``keygen --passphrase FILE``: the word argparse gave --passphrase is the file (None when the
    arguments are good, else the exit code, said in one line)."""
    if args.file is None and args.passphrase:
        args.file, args.passphrase = Path(args.passphrase), ""
    if args.file is None:
        print("lavlink keygen: error: the following arguments are required: FILE", file=sys.stderr)
        return EXIT_USAGE
    return None


def save_key(path: Path, key: bytes, *, force: bool) -> int | None:
    """Write a key file for ``lavlink keygen``: None when written, else the exit code (said in one line)."""
    from lavlink.mavlink.signing import write_key

    try:
        write_key(path, key, force=force)
    except FileExistsError:
        print(f"lavlink: error: {path} exists; pass --force to replace the key "
              "(peers holding the old key will be locked out)", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:
        print(f"lavlink: error: {path}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    return None


def run_keygen(args: argparse.Namespace) -> int:
    import secrets

    from lavlink.mavlink.signing import KEY_BYTES

    if (bad := _file_and_word(args)) is not None:
        return bad
    if args.passphrase is not None:
        return run_keygen_passphrase(args)
    if (failed := save_key(args.file, secrets.token_bytes(KEY_BYTES), force=args.force)) is not None:
        return failed
    print(f"signing key written to {args.file} (mode 600)")
    return 0


def run_keygen_passphrase(args: argparse.Namespace) -> int:
    from lavlink.operator.keys import MIN_GOOD_LENGTH, PassphraseError, passphrase_key, weak

    passphrase = args.passphrase
    if not passphrase:
        if sys.stdin.isatty():
            passphrase = getpass.getpass("passphrase: ")
            if getpass.getpass("again: ") != passphrase:
                print("lavlink: error: the passphrases differ", file=sys.stderr)
                return EXIT_USAGE
        else:
            passphrase = sys.stdin.readline().strip()
    try:
        key = passphrase_key(passphrase)
    except PassphraseError as exc:
        print(f"lavlink: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if (failed := save_key(args.file, key, force=args.force)) is not None:
        return failed
    if weak(passphrase):
        print(f"lavlink: warning: a passphrase of {len(passphrase)} characters can be guessed offline from one "
              f"captured signed frame; use {MIN_GOOD_LENGTH} or more random characters", file=sys.stderr)
    print(f"signing key written to {args.file} (mode 600), derived from the passphrase as MAVProxy's "
          "`signing key PASSPHRASE` derives it")
    return EXIT_OK
