"""Write docs/cli.md from the click command definitions of ``paraswarm``, and the field
tables of docs/scenario.md from the scenario schema's declared fields.

Run: python scripts/gen_cli_docs.py          (rewrites both)
     python scripts/gen_cli_docs.py --check  (exit 1 if either differs from the code)

docs/scenario.md is written by hand but for its tables: each stands between
``<!-- fields: TABLE ... -->`` and ``<!-- /fields -->`` (TABLE a key of
:data:`paraswarm.scenario.schema.TABLES`, or ``top`` for the top-level fields).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import click

from paraswarm.cli import main

DOC = Path(__file__).resolve().parents[1] / "docs" / "cli.md"
SCENARIO_DOC = Path(__file__).resolve().parents[1] / "docs" / "scenario.md"
_BLOCK = re.compile(r"(<!-- fields: (\S+)[^\n]*-->\n)(.*?)(<!-- /fields -->)", re.S)


def _commands(group: click.Group, prefix: str):
    ctx = click.Context(group, info_name=prefix)
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        yield f"{prefix} {name}", cmd
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, f"{prefix} {name}")


def _usage(cmd: click.Command, path: str) -> str:
    ctx = click.Context(cmd, info_name=path)
    return " ".join(cmd.collect_usage_pieces(ctx))


def _kind(p: click.Option) -> str:
    if p.is_flag:
        return "flag"
    if isinstance(p.type, click.Choice):
        return " \\| ".join(map(str, p.type.choices))
    if isinstance(p.type, (click.IntRange, click.FloatRange)):
        return f"{'integer' if isinstance(p.type, click.IntRange) else 'number'} {p.type._describe_range()}"
    return {"text": "SECTION.FIELD=VALUE" if p.name == "assignments" else "text", "integer": "integer",
            "float": "number", "directory": "directory", "file": "file"}.get(p.type.name, p.type.name)


def _option_row(p: click.Parameter) -> str:
    if isinstance(p, click.Argument):
        what = "a built-in scenario name or a scenario TOML file" if p.name == "scenario" else p.name
        default = f" (default {p.default})" if p.default is not None else " (optional)"
        return f"| `{p.human_readable_name}` | argument | {what}{default} |"
    names = " / ".join(f"`{o}`" for o in (*p.opts, *p.secondary_opts))
    kind = _kind(p)
    default = ""
    if p.show_default and p.default is not None and not p.is_flag:
        default = f" (default {p.default})"
    elif p.is_flag and p.secondary_opts and p.default is not None:  # None: the help says what decides
        default = f" (default {'--' if p.default else '--no-'}{p.name.replace('_', '-')})"
    multiple = " (repeatable)" if p.multiple else ""
    help_text = " ".join((p.help or "").split()).replace("|", "\\|")
    return f"| {names} | {kind}{multiple} | {help_text}{default} |"


def render() -> str:
    out = ["# Command line", "",
           "Generated from the command definitions by `scripts/gen_cli_docs.py` (the test suite checks it is",
           "current). `paraswarm COMMAND --help` prints the same. Every command that takes a scenario takes a",
           "built-in name (`paper`) or a TOML file; bad input exits with status 2 and one line naming the",
           "field and the fix.", ""]
    for path, cmd in _commands(main, "paraswarm"):
        out += [f"## `{path}`", "", " ".join((cmd.help or "").split()), ""]
        if isinstance(cmd, click.Group):
            continue
        out += ["```", f"{path} {_usage(cmd, path)}", "```", ""]
        params = [p for p in cmd.params if p.name != "help"]
        if params:
            out += ["| option | value | meaning |", "|---|---|---|"]
            out += [_option_row(p) for p in params]
            out.append("")
    return "\n".join(out)


def scenario_tables() -> dict[str, str]:
    """``{marker: Markdown table}`` of every scenario table's declared fields."""
    from paraswarm.scenario.declared import markdown_table
    from paraswarm.scenario.schema import TABLES

    out = {"top": markdown_table(TABLES[""], ("name", "seed"))}
    out.update({key: markdown_table(cls) for key, cls in TABLES.items() if key})
    return out


def render_scenario(text: str) -> str:
    """``text`` (docs/scenario.md) with every generated block replaced by its table.

    Raises
    ------
    KeyError
        A block names no table of the schema.
    """
    tables = scenario_tables()
    return _BLOCK.sub(lambda m: f"{m.group(1)}{tables[m.group(2)]}\n{m.group(4)}", text)


def main_() -> int:
    outputs = {DOC: render()}
    current_scenario = SCENARIO_DOC.read_text(encoding="utf-8")
    outputs[SCENARIO_DOC] = render_scenario(current_scenario)
    if "--check" in sys.argv[1:]:
        stale = [p for p, text in outputs.items() if (p.read_text(encoding="utf-8") if p.exists() else "") != text]
        for p in stale:
            print(f"{p} is stale: run python scripts/gen_cli_docs.py", file=sys.stderr)
        return 1 if stale else 0
    for p, text in outputs.items():
        p.write_text(text, encoding="utf-8")
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main_())
