"""Regenerate the golden records of the four reference flights (``tests/golden/``).

When: a change that means to change how the reference flights fly (a new default, a
model or solver change) makes ``tests/test_golden.py`` fail. Regenerate, read what it
prints changed, review ``git diff tests/golden/``, and commit the records with the
change that moved them, saying why in the commit message. A change that means to keep
the flights as they are must not need this.

How: ``python3 scripts/regen_golden.py [NAME ...]`` flies the named flights (default all
four: s1, s2, s5o3, s3x; 30-60 s each) in one process exactly as the test does (the C
code waited for, ``PARASWARM_CODEGEN_WAIT=1``), prints per flight what differs from the
stored record beyond the test's tolerances (or that nothing does), and rewrites
``tests/golden/<name>.json`` of the flights that differ (a flight within the tolerances
keeps its record; ``--force`` rewrites it too). ``--check`` prints the differences and
writes nothing (exit status 1 when a flight differs).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _golden():
    """``tests/test_golden.py`` as a module: the flights, the digest and the comparison."""
    spec = importlib.util.spec_from_file_location("test_golden", ROOT / "tests" / "test_golden.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main(argv=None) -> int:
    g = _golden()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", metavar="NAME", help=f"flights to regenerate (default all: "
                                                             f"{', '.join(g.FLIGHTS)})")
    ap.add_argument("--check", action="store_true", help="print the differences, write nothing")
    ap.add_argument("--force", action="store_true", help="rewrite also the records within the tolerances")
    args = ap.parse_args(argv)
    unknown = [n for n in args.names if n not in g.FLIGHTS]
    if unknown:
        print(f"regen_golden: error: NAME {unknown[0]!r} is not a reference flight; give one of "
              f"{', '.join(g.FLIGHTS)}", file=sys.stderr)
        return 2
    os.environ["PARASWARM_CODEGEN_WAIT"] = "1"
    g.GOLDEN_DIR.mkdir(parents=True, exist_ok=True)
    changed = 0
    for name in args.names or list(g.FLIGHTS):
        print(f"{name}: {g.command(name)} ...", flush=True)
        res, sc = g.fly_flight(name)
        new = g.digest(res, sc, name)
        path = g.GOLDEN_DIR / f"{name}.json"
        if not path.exists():
            diff = ["no stored record"]
            print("  no stored record")
        else:
            diff = g.differences(g.load(name), new)
            if diff:
                print(f"  {len(diff)} quantities differ beyond the tolerances:")
                for line in diff:
                    print(f"    {line}")
            else:
                same = path.read_text(encoding="utf-8") == g.dumps(new)
                print("  the same flight" + ("" if same else " (within the tolerances, not to the stored digit)"))
        changed += bool(diff)
        if not args.check and (diff or args.force):
            path.write_text(g.dumps(new), encoding="utf-8")
            print(f"  wrote {path.relative_to(ROOT)}")
    return 1 if args.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())
