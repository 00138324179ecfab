"""The settings tree on a bench script's command line: ``--set SECTION.FIELD=VALUE``
(repeatable), parsed and validated as ``paraswarm run --set`` does."""

from __future__ import annotations

import argparse
import sys

from paraswarm.settings import Settings, SettingsError


def add_set_argument(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--set", dest="assignments", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                    help="set one setting (repeatable; paraswarm settings lists them all)")


def settings_from_args(args: argparse.Namespace, base: Settings | None = None) -> Settings:
    """``base`` (default: the defaults) with the ``--set`` assignments applied; a bad one
    exits with status 2 and one line naming the key."""
    try:
        return (base or Settings()).with_assignments(args.assignments)
    except SettingsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
