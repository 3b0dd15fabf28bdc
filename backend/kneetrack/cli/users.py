"""``kneetrack users add|list|passwd|remove``: accounts from the command line (set-up, scripts).
Passwords are read from stdin, one line. Uses the same data dir / database as ``kneetrack serve``."""

from __future__ import annotations

import argparse
import sys

from kneetrack.errors import InputError


def register(subparsers: argparse._SubParsersAction) -> None:
    from kneetrack.cli.serve import add_storage_options

    p = subparsers.add_parser("users", help="add, list, change or remove the service's user accounts",
                              description="Manage the accounts of the kneetrack service. Passwords are read "
                                          "from stdin (one line).")
    sub = p.add_subparsers(dest="users_command", metavar="ACTION", required=True)
    add = sub.add_parser("add", help="create a user (password from stdin)")
    add.add_argument("name")
    add.add_argument("--role", required=True, choices=("admin", "coach", "athlete"))
    add.add_argument("--club", default=None, help="the user's club, created if new (default: the only club, "
                                                  "else 'Club')")
    add.add_argument("--athlete-id", type=int, default=None, help="an athlete's account: their athlete's id")
    sub.add_parser("list", help="list the users: name, role, club (and athlete id)")
    pw = sub.add_parser("passwd", help="set a user's password (from stdin); ends their sessions")
    pw.add_argument("name")
    rm = sub.add_parser("remove", help="remove a user")
    rm.add_argument("name")
    for action in sub.choices.values():
        add_storage_options(action)
    p.set_defaults(func=run)


def _password() -> str:
    line = sys.stdin.readline().rstrip("\r\n")
    if not line:
        raise InputError("give the password on stdin, one line (e.g. `echo \"$PASSWORD\" | kneetrack users ...`).")
    return line


def _default_club(db) -> str:
    from sqlalchemy import select

    from kneetrack.service.auth.accounts import FIRST_CLUB
    from kneetrack.service.models import Club

    names = list(db.scalars(select(Club.name).order_by(Club.id)).all())
    return names[0] if len(names) == 1 else FIRST_CLUB


def run(args: argparse.Namespace) -> int:
    from kneetrack.cli.serve import _settings
    from kneetrack.service.auth import accounts
    from kneetrack.service.db import make_engine, make_sessionmaker, run_migrations, session_scope
    from kneetrack.service.errors import ServiceError
    from kneetrack.service.models import Club

    settings = _settings(args)
    engine = make_engine(settings)
    run_migrations(engine)
    factory = make_sessionmaker(engine)
    try:
        with session_scope(factory) as db:
            if args.users_command == "add":
                club = accounts.club_named(db, args.club or _default_club(db))
                user = accounts.create_user(db, club, args.name, _password(), args.role, args.athlete_id)
                print(f"kneetrack users: added {user.username} ({user.role}, club {club.name})")
            elif args.users_command == "list":
                from sqlalchemy import select

                from kneetrack.service.models import User

                for u in db.scalars(select(User).order_by(User.username)):
                    athlete = f"\tathlete {u.athlete_id}" if u.athlete_id else ""
                    print(f"{u.username}\t{u.role}\t{db.get(Club, u.club_id).name}{athlete}")
            else:
                user = accounts.find_user(db, args.name)
                if user is None:
                    raise InputError(f"there is no user named {args.name!r} (see `kneetrack users list`).")
                if args.users_command == "passwd":
                    accounts.set_password(db, user, _password())
                    print(f"kneetrack users: new password for {user.username}; their sessions ended")
                else:
                    db.delete(user)
                    print(f"kneetrack users: removed {user.username}")
    except ServiceError as exc:
        raise InputError(exc.message) from None
    finally:
        engine.dispose()
    return 0
