"""``sorter-opcua``: the OPC UA server's users (``user add NAME --role ROLE`` reads the password
from stdin; ``user remove NAME``; ``user list``)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from sorter_gui import cli_common
from sorter_gui.cell.opcua_users import UsersError, UsersFile, users_file
from sorter_gui.cell.remote import RemoteRole

PROG = "sorter-opcua"


def build_parser() -> argparse.ArgumentParser:
    p = cli_common.make_parser(
        PROG,
        "The OPC UA server's users and their roles (viewer: reads, Stop, EmergencyStop; "
        "operator: also Start, Pause, Resume, ResetFault; engineer: also SelectRecipe).",
        epilog=f"example: echo SECRET | {PROG} user add plc --role operator",
    )
    p.add_argument("--users", type=Path, default=None, help=f"users file (default {users_file()})")
    sub = cli_common.add_subcommands(p, dest="what", required=True)
    user = cli_common.add_subcommands(
        sub.add_parser("user", help="add, remove or list users"), dest="action", required=True
    )
    add = user.add_parser(
        "add", help="add a user (or set its role and password); the password is read from stdin"
    )
    add.add_argument("name", help="the user name the client signs in with")
    add.add_argument(
        "--role", required=True, choices=[str(r) for r in RemoteRole], help="what the user may do"
    )
    remove = user.add_parser("remove", help="remove a user")
    remove.add_argument("name", help="the user to remove")
    user.add_parser("list", help="the users and their roles")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    users = UsersFile(args.users)
    try:
        if args.action == "add":
            password = sys.stdin.readline().rstrip("\r\n")
            users.add(args.name, RemoteRole(args.role), password)
            print(f"{PROG}: user {args.name} ({args.role}) saved in {users.path}")
        elif args.action == "remove":
            users.remove(args.name)
            print(f"{PROG}: user {args.name} removed from {users.path}")
        else:
            for name, record in users.load().items():
                print(f"{name}\t{record.role}")
    except (UsersError, OSError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
