"""``rayduff users add NAME [--admin]``, ``rayduff users list``: the users file of a server.

``add`` makes the user a token, prints it once (on stdout, alone, so that a script can take
it) and writes only its hash into the users file (``--file``, default ``$RAYDUFF_USERS_FILE``;
:mod:`service.users`); the server re-reads the file when it changes, so no restart is needed.
Like ``rayduff serve`` it works on the server's side, and is the other command that imports
the server's code (docs/architecture.md).
"""

from __future__ import annotations

import json
import os
import sys

HELP = "manage the users of a server: add one (its token is printed once), list them"
ENV = "RAYDUFF_USERS_FILE"


def register(subparsers) -> None:
    p = subparsers.add_parser("users", help=HELP, description=HELP)
    sub = p.add_subparsers(dest="users_command", metavar="ACTION", required=True)
    add = sub.add_parser("add", help="add a user (or give one a new token, --replace) and print its token once")
    add.add_argument("name", help="the user's name (letters, digits, '_', '.', '-')")
    add.add_argument("--admin", action="store_true", help="an admin: reads and dismisses every job")
    add.add_argument("--replace", action="store_true", help="give an existing user a new token (the old one stops working)")
    listing = sub.add_parser("list", help="the users: name and whether an admin")
    listing.add_argument("--json", action="store_true", help="print them as JSON")
    for q in (add, listing):
        q.add_argument("--file", default=None, metavar="PATH", help=f"the users file (default ${ENV})")
    p.set_defaults(func=run)


def run(args) -> int:
    # the server's module, imported only by this command (as serve imports the server): the
    # rest of the CLI stays a client that loads nothing of it
    from service.users import UsersFileError, add_user, load_users  # noqa: PLC0415  (server side only)

    path = args.file or os.environ.get(ENV)
    if not path:
        print(f"rayduff users: error: --file: no users file given (nor ${ENV})", file=sys.stderr)
        return 2
    try:
        if args.users_command == "add":
            token = add_user(path, args.name, admin=args.admin, replace=args.replace)
            print(token)
            print(f"rayduff users: {'admin ' if args.admin else ''}{args.name} added to {path}; its token is above, "
                  "shown this once (only its hash is kept)", file=sys.stderr)
            return 0
        users = [e.user for e in load_users(path)]
    except UsersFileError as exc:
        print(f"rayduff users: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps([{"name": u.name, "admin": u.admin} for u in users], indent=2))
    else:
        for u in users:
            print(f"{u.name}{'  (admin)' if u.admin else ''}")
    return 0
