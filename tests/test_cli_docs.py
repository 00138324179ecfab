"""docs/cli.md is generated from the click commands (scripts/gen_cli_docs.py) and current."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _generator():
    spec = importlib.util.spec_from_file_location("gen_cli_docs", ROOT / "scripts" / "gen_cli_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_cli_doc_is_current():
    gen = _generator()
    assert (ROOT / "docs" / "cli.md").read_text(encoding="utf-8") == gen.render(), \
        "docs/cli.md is stale: run python scripts/gen_cli_docs.py"


def test_cli_doc_lists_every_command_and_option():
    import click

    from paraswarm.cli import main

    text = _generator().render()
    for path, cmd in _generator()._commands(main, "paraswarm"):
        assert f"## `{path}`" in text
        for p in cmd.params:
            if isinstance(p, click.Option) and p.name != "help":
                assert f"`{p.opts[0]}`" in text, (path, p.opts[0])
