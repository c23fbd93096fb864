"""``coachable admin create NAME``: a dashboard account, its password hashed with argon2.

The name and the password must pass ``server.admin.passwords`` (no common or trivial password,
no look-alike of another account's name); a refusal names what is wrong and exits with 2.
"""

from __future__ import annotations

import argparse
import getpass
import sys

from coachable.serve_command import add_database_option, settings_from, study_database


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable admin``."""
    parser.add_argument("action", choices=("create",), help="create: a new dashboard account")
    parser.add_argument(
        "username",
        help="the account's login name: letters A-Z and a-z, digits and . _ - @ (case is ignored)",
    )
    parser.add_argument(
        "--password-stdin",
        action="store_true",
        help="read the password from the first line of standard input instead of asking",
    )
    add_database_option(parser)


NO_TERMINAL = (
    "password: standard input is not a terminal, so there is no one to ask; pass the password "
    "on the first line of standard input with --password-stdin, e.g. "
    "`coachable admin create NAME --password-stdin < password.txt`"
)


def read_password(from_stdin: bool) -> str:
    """The new password: one line of stdin, or typed twice at a prompt (on a terminal only)."""
    if from_stdin:
        return sys.stdin.readline().rstrip("\n")
    if not sys.stdin.isatty():
        raise ValueError(NO_TERMINAL)
    try:
        password = getpass.getpass("password: ")
        again = getpass.getpass("again: ")
    except EOFError:
        raise ValueError("password: none given (the input ended)") from None
    if again != password:
        raise ValueError("password: the two entries differ")
    return password


def run(args: argparse.Namespace) -> int:
    """Create the account in the study database (migrating the embedded file first)."""
    from server.admin.accounts import create_admin

    password = read_password(args.password_stdin)
    settings = settings_from(args)
    with study_database(settings) as db:
        account = db.call(create_admin, args.username, password)
    print(f"created dashboard account {account.username!r}")
    return 0
