"""The project's own files: CITATION.cff is valid CFF 1.2.0, the license matches pyproject, and the README and
docs name no machine's absolute path."""

import json
import re
import tomllib
from pathlib import Path

import jsonschema
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CFF_SCHEMA = Path(__file__).with_name("cff-1.2.0.schema.json")
"""The Citation File Format 1.2.0 schema as published (citation-file-format.github.io/1.2.0/schema.json)."""
MACHINE_PATH = re.compile(r"(?<![\w.])/(work|tmp|home|root)/")
"""An absolute path on some machine: the docs name paths relative to the repository or a placeholder."""
TEXT_SUFFIXES = {".md", ".csv", ".json", ".yml", ".yaml", ".txt", ".py"}


def _citation() -> dict:
    # YAML reads an unquoted date as a date; the schema, like CFF, wants the string.
    return json.loads(json.dumps(yaml.safe_load((ROOT / "CITATION.cff").read_text()), default=str))


def _validator() -> jsonschema.Draft7Validator:
    return jsonschema.Draft7Validator(json.loads(CFF_SCHEMA.read_text()))


def test_citation_cff_is_valid_cff_1_2_0():
    citation = _citation()
    errors = [f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in _validator().iter_errors(citation)]
    assert not errors
    assert citation["cff-version"] == "1.2.0"
    paper = citation["references"][0]
    assert [a["family-names"] for a in paper["authors"]] == ["Mazhari", "Kumar"]


@pytest.mark.parametrize("breakage", [{"cff-version": "1.1.0"}, {"authors": []}, {"type": "program"}])
def test_the_schema_refuses_a_broken_citation(breakage):
    assert list(_validator().iter_errors({**_citation(), **breakage}))


def test_license_is_the_one_pyproject_declares():
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["license"]
    text = (ROOT / "LICENSE").read_text()
    assert declared == "MIT" and text.startswith("MIT License") and "The puma560-mujoco authors" in text
    assert _citation()["license"] == declared


def test_readme_and_docs_name_no_absolute_machine_path():
    files = [ROOT / "README.md", *(p for p in (ROOT / "docs").rglob("*") if p.suffix in TEXT_SUFFIXES)]
    found = [f"{p.relative_to(ROOT)}:{n}: {line.strip()[:100]}" for p in files
             for n, line in enumerate(p.read_text().splitlines(), 1) if MACHINE_PATH.search(line)]
    assert not found


def test_the_machine_path_pattern_catches_what_it_should():
    assert MACHINE_PATH.search("--out /work/runs/x") and MACHINE_PATH.search("(/tmp/a)")
    assert not MACHINE_PATH.search("docs/results/work/x") and not MACHINE_PATH.search("https://a.org/home/x")


def test_the_top_level_pages_link_to_files_that_exist():
    link = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
    dead = [f"{name}: {target}" for name in ("README.md", "CONTRIBUTING.md", "CHANGELOG.md")
            for target in link.findall((ROOT / name).read_text())
            if "://" not in target and not (ROOT / target).exists()]
    assert not dead


def test_the_readme_keeps_the_quick_start_commands():
    readme = (ROOT / "README.md").read_text()
    assert ("python3 -m venv .venv && . .venv/bin/activate && pip install -e . && "
            "puma560 reproduce --quick --out results") in readme
    assert 'python3 -m venv .venv && . .venv/bin/activate && pip install -e ".[test]" && python -m pytest' in readme


def test_the_cli_reference_lists_every_command_and_flag_of_the_parser():
    """The site's CLI page is rendered from the parser (docs/hooks/cli.py): every command, nested subcommands
    (`bench compare`) included, has its section, and every flag of each appears in it."""
    import importlib.util

    from puma_env.cli import build_parser

    spec = importlib.util.spec_from_file_location("cli_hook", ROOT / "docs" / "hooks" / "cli.py")
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    parser = build_parser()
    page = hook.render(parser)
    names = [name for name, _ in hook.commands(parser)]
    assert {"tune", "analyze", "bench", "bench compare", "bench problems"} <= set(names)
    sections = page.split("\n## ")[1:]
    for name, command in hook.commands(parser):
        section = next(s for s in sections if s.split("\n", 1)[0] == name)
        for action in command._actions:
            for flag in [] if action.dest == "help" else action.option_strings:
                assert f"`{flag}`" in section, (name, flag)


def test_the_version_has_one_source():
    """pyproject.toml reads puma_env.__version__; CITATION.cff states the same version."""
    import puma_env

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "puma_env.__version__"}
    assert str(_citation()["version"]) == puma_env.__version__
