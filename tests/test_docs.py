"""The user docs cannot drift from the code: docs/tuning.md has one row per field of the
settings tree, with its current default, and names no other; every experiment the docs
link exists, and experiments/README.md indexes every experiment directory."""

import re
from pathlib import Path

import pytest

from paraswarm.settings import SECTIONS, Settings, _toml_value, _tree_fields

ROOT = Path(__file__).resolve().parents[1]
TUNING = ROOT / "docs" / "tuning.md"
EXPERIMENTS = ROOT / "experiments"
_ROW = re.compile(r"^\| `([a-z_]+)\.([a-z_0-9]+)` \| `([^`]*)`")


def _tuning_rows() -> dict[str, str]:
    """``{"section.field": default cell}`` of docs/tuning.md's table rows."""
    rows: dict[str, str] = {}
    for line in TUNING.read_text(encoding="utf-8").splitlines():
        m = _ROW.match(line)
        if m:
            key = f"{m.group(1)}.{m.group(2)}"
            assert key not in rows, f"docs/tuning.md: {key} has two rows"
            rows[key] = m.group(3)
    return rows


def _settings_defaults() -> dict[str, str]:
    s = Settings()
    return {f"{sec}.{f.name}": _toml_value(getattr(getattr(s, sec), f.name))
            for sec, cls in SECTIONS.items() for f in _tree_fields(cls)}


def test_every_setting_has_a_row_in_tuning_md_and_every_row_names_a_setting():
    rows, fields = _tuning_rows(), _settings_defaults()
    assert sorted(set(fields) - set(rows)) == [], "settings without a row in docs/tuning.md"
    assert sorted(set(rows) - set(fields)) == [], "rows of docs/tuning.md that name no setting"


def test_tuning_md_states_every_default_as_the_settings_tree_has_it():
    rows, fields = _tuning_rows(), _settings_defaults()
    wrong = {k: (rows[k], v) for k, v in fields.items() if k in rows and rows[k] != v}
    assert wrong == {}, "docs/tuning.md default differs from the settings tree (doc, code)"


def _experiment_dirs() -> list[str]:
    return sorted(p.name for p in EXPERIMENTS.iterdir() if p.is_dir())


@pytest.mark.parametrize("name", _experiment_dirs())
def test_every_experiment_has_a_readme_and_its_data(name):
    d = EXPERIMENTS / name
    text = (d / "README.md").read_text(encoding="utf-8")
    for part in ("**Question.**", "**Answer.**", "**Reproduce.**"):
        assert part in text, f"experiments/{name}/README.md lacks {part}"
    assert (d / "campaign.toml").is_file() or (d / "results.txt").is_file()
    if (d / "campaign.toml").is_file():
        assert (d / "results" / "stats.json").is_file()
        assert f"paraswarm campaign run experiments/{name}/campaign.toml" in text


def test_the_experiment_index_lists_every_experiment_and_only_those():
    index = (EXPERIMENTS / "README.md").read_text(encoding="utf-8")
    listed = re.findall(r"^\| \[([^\]]+)\]\(\1/README\.md\) \|", index, flags=re.M)
    assert sorted(listed) == _experiment_dirs()


def test_every_experiment_the_docs_name_exists():
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    missing = []
    for path in docs:
        if path.name == "CHANGELOG.md":  # history names what existed then
            continue
        for name in re.findall(r"experiments/([A-Za-z0-9_.-]+)", path.read_text(encoding="utf-8")):
            if name not in ("README.md", "NAME") and not (EXPERIMENTS / name).is_dir():
                missing.append(f"{path.relative_to(ROOT)}: experiments/{name}")
    assert missing == []
