"""The pages of ``docs/`` (and the command lines of the README) are exercised.

- every ``$ fsf-opt`` example in ``docs/*.md`` runs and prints what it shows;
- every ``fsf-opt`` command line written on a page is accepted by ``build_parser()``, and
  every ``--option`` named on a page exists;
- ``docs/cli.md`` documents every option of every command, in that command's section;
- ``docs/api.md``: its ``>>>`` blocks run as doctests, and its tables of public names list
  exactly each module's ``__all__``;
- ``docs/trust.md``: its sections, the exit statuses, and each limit against the constant
  in the code it names;
- ``docs/problem-files.md``: its TOML snippet is valid and names real structure fields;
- every relative link resolves, anchors included.
"""

from __future__ import annotations

import argparse
import doctest
import importlib
import math
import re
import sys
from pathlib import Path

import pytest
import tomllib

sys.path.insert(0, str(Path(__file__).parent))

from doc_snippets import (  # noqa: E402
    DOCS,
    README,
    ROOT,
    argv_variants,
    blocks,
    check_example,
    cli_examples,
    command_lines,
    example_cases,
    options,
    prose,
    sections,
)

from fsf_opt.commands.cli import build_parser  # noqa: E402

DOC = ROOT / "docs"
CLI, API, TRUST, PROBLEM_FILES = (DOC / "cli.md", DOC / "api.md", DOC / "trust.md",
                                  DOC / "problem-files.md")
PAGES = [README, ROOT / "CHANGELOG.md", *DOCS]


def _subparsers() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return parser, dict(action.choices)


def _option_strings(p: argparse.ArgumentParser) -> set[str]:
    return {s for a in p._actions for s in a.option_strings if s.startswith("--")}


def _all_options() -> set[str]:
    top, subs = _subparsers()
    return _option_strings(top).union(*(_option_strings(p) for p in subs.values()))


def _cli_sections() -> dict[str, str]:
    """``{command: its section of docs/cli.md}``."""
    out = {}
    for head, body in sections(CLI.read_text()).items():
        m = re.fullmatch(r"`fsf-opt (\w+)`", head)
        if m:
            out[m.group(1)] = body
    return out


# ------------------------------------------------------------------ examples and command lines
@pytest.mark.parametrize(("command", "shown"),
                         [c for page in DOCS for c in example_cases(page, pytest)])
def test_docs_cli_example_matches_real_output(command, shown, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    check_example(command, shown, tmp_path, capsys, "docs")


def test_docs_have_examples_to_run():
    cmds = [c for page in DOCS for c, _ in cli_examples(page.read_text())]
    assert any(c.startswith("fsf-opt reproduce") for c in cmds)
    assert any(c.startswith("fsf-opt design") and "certify" in c for c in cmds)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_command_line_parses(page, capsys):
    _, subs = _subparsers()
    lines = command_lines(page.read_text())
    for line in lines:
        words = line.split()
        if len(words) == 2:            # a command named in prose: `fsf-opt design`
            assert words[1] in subs, f"{page.name}: unknown command in `{line}`"
            continue
        for argv in argv_variants(line):
            try:
                build_parser().parse_args(argv)
            except SystemExit as exc:
                ok = exc.code == 0 and ("--help" in argv or "--version" in argv)
                err = capsys.readouterr().err.strip().splitlines()[-1:]
                assert ok, f"{page.name}: `fsf-opt {' '.join(argv)}` is rejected: {err}"
            except Exception as exc:  # noqa: BLE001 -- a parser that raises instead of exiting
                pytest.fail(f"{page.name}: `fsf-opt {' '.join(argv)}` is rejected: {exc}")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_option_named_exists(page):
    unknown = options(page.read_text()) - _all_options()
    assert not unknown, f"{page.name} names options that no command has: {sorted(unknown)}"


def test_command_lines_are_found():
    # the extractor itself: spans, chains, pipes, alternatives, synopsis blocks skipped
    text = ("Run `fsf-opt design P --loop a|b && fsf-opt certify D | tail -3`, "
            "`python -m fsf_opt problems`.\n```text\nfsf-opt design X [--out DIR]\n```\n")
    assert command_lines(text) == ["fsf-opt design P --loop a|b", "fsf-opt certify D",
                                   "fsf-opt problems"]
    assert argv_variants("fsf-opt x --loop a|b") == [["x", "--loop", "a"], ["x", "--loop", "b"]]


# ------------------------------------------------------------------ docs/cli.md
def test_cli_reference_has_a_section_per_command():
    _, subs = _subparsers()
    assert set(_cli_sections()) == set(subs)


def test_cli_reference_documents_every_option():
    # an option every command takes (`--quiet`) may be documented once, in "Common behaviour"
    top, subs = _subparsers()
    docs = _cli_sections()
    shared = set.intersection(*(_option_strings(p) for p in subs.values())) - {"--help"}
    missing = {name: sorted(_option_strings(p) - {"--help"} - shared - options(docs[name]))
               for name, p in subs.items()}
    assert not any(missing.values()), f"options missing from docs/cli.md: {missing}"
    common = options(sections(CLI.read_text())["Common behaviour"])
    assert (_option_strings(top) | shared) - {"--help"} <= common
    assert {"--quiet", "--debug", "--version"} <= common


def test_cli_sections_name_only_their_own_options():
    # a command line of another command (`fsf-opt implement ...`, `implement --method gl`) is
    # checked by the parser test; every other option a section names must be its command's
    top, subs = _subparsers()
    other = "`(?:fsf-opt )?(?:" + "|".join(subs) + ") [^`]*`"
    for name, body in _cli_sections().items():
        named = options(re.sub(other, "", prose(body)))
        named |= options("\n".join(b for info, b in blocks(body) if info == "text"))
        foreign = named - _option_strings(subs[name]) - _option_strings(top)
        assert not foreign, f"section `fsf-opt {name}` of docs/cli.md names {sorted(foreign)}"


def test_exit_statuses_agree():
    for page in (CLI, TRUST):
        text = page.read_text()
        for status in ("0", "1", "2", "130", "143"):
            assert re.search(rf"(?<![\d.]){status}(?![\d.])", text), (page.name, status)
    assert "SIGINT" in TRUST.read_text() and "SIGTERM" in TRUST.read_text()


# ------------------------------------------------------------------ docs/api.md
def test_api_page_doctests_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    parser = doctest.DocTestParser()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    globs: dict = {"__name__": "api_md"}
    tests = [b for info, b in blocks(API.read_text()) if info == "python" and ">>>" in b]
    assert len(tests) >= 3
    for i, body in enumerate(tests):
        test = parser.get_doctest(body, globs, f"docs/api.md block {i + 1}", str(API), 0)
        runner.run(test, clear_globs=False)
        globs = test.globs
    result = runner.summarize(verbose=False)
    assert result.attempted > 20 and result.failed == 0, "docs/api.md doctests fail (above)"


@pytest.mark.parametrize("module", ["fsf_opt", "verification", "fsf_opt.interop",
                                    "fsf_opt.simulate"])
def test_api_page_lists_exactly_the_public_names(module):
    names = sections(sections(API.read_text())["Public names"], "### ")[f"`{module}`"]
    listed = re.findall(r"^\| `(\w+)` \|", names, re.M)
    assert len(listed) == len(set(listed))
    assert set(listed) == set(importlib.import_module(module).__all__)


# ------------------------------------------------------------------ docs/trust.md
def test_trust_page_has_its_sections():
    heads = set(sections(TRUST.read_text()))
    assert {"What fsf-opt reads", "What it validates", "What it recomputes",
            "Exit statuses and signals", "Limits"} <= heads
    reads = sections(TRUST.read_text())["What fsf-opt reads"]
    for item in ("Problem files", "Matrix", "Label files", "design.json", "FSF_OPT_CACHE"):
        assert item in reads


def _numbers(text: str) -> set[float]:
    return {float(x) for x in re.findall(r"(?<![\w.])\d+(?:\.\d+)?(?:e\d+)?", text)}


def test_trust_limits_match_the_code():
    rows = re.findall(r"^\| (.+?) \| (.+?) \| (.+?) \|$", sections(TRUST.read_text())["Limits"],
                      re.M)
    checked = 0
    for _what, limit, where in rows[2:]:
        for path, const in re.findall(r"`([\w/]+)\.py` \(`(\w+)`\)", where):
            value = getattr(importlib.import_module(path.replace("/", ".")), const)
            assert any(math.isclose(value, x) for x in _numbers(limit)), (const, value, limit)
            checked += 1
    assert checked >= 10


# ------------------------------------------------------------------ docs/problem-files.md
def test_problem_file_snippet_is_valid_toml():
    from fsf_opt.model.problem_sections import _STRUCTURE_FIELDS

    (snippet,) = [b for info, b in blocks(PROBLEM_FILES.read_text()) if info == "toml"]
    data = tomllib.loads(snippet)
    assert set(data) <= _STRUCTURE_FIELDS["matrices"]
    shipped = [v for v in data.values() if isinstance(v, str) and v.startswith("frame/")]
    shipped += [v["file"] for v in data.values() if isinstance(v, dict)
                and str(v.get("file", "")).startswith("frame/")]
    assert shipped and all((ROOT / "problems" / p).is_file() for p in shipped)


# ------------------------------------------------------------------ links
def _slug(heading: str) -> str:
    s = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return s.replace(" ", "-")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_relative_links_resolve(page):
    for target in re.findall(r"\]\(([^)\s]+)\)", prose(page.read_text())):
        if re.match(r"\w+://", target):
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        assert dest.exists(), f"{page.name}: broken link {target}"
        if anchor and dest.suffix == ".md":
            heads = [line.lstrip("#").strip() for line in dest.read_text().splitlines()
                     if line.startswith("#")]
            assert anchor in {_slug(h) for h in heads}, f"{page.name}: no anchor {target}"
