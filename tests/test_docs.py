"""The docs name only what exists: CLI options, config keys, repository paths and links.

Read from README.md and docs/*.md, inside code (inline spans and fenced blocks):

- ``granclog <command> ... --option``: the command is a subcommand of the click
  group and every option after it (up to the end of the shell command) is one
  of its options or the group's;
- ``section.key`` (``dynamics.delta``) and ``[section]`` / ``key = value`` in TOML
  blocks: a key of ``granclog/config/schema.py`` (a dotted name that is a module,
  ``engine.arch``, is not a key);
- ``configs/...``, ``scripts/...``, ``docs/...``, ``granclog/...``, ``tests/...``,
  ``.ci/...``: the path exists in the repository;

and every relative Markdown link ``[text](path#anchor)`` points at an existing
file and, with an anchor into a Markdown file, at one of its headings.
No simulation runs: the CLI is read from its click objects.
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]

FENCE = re.compile(r"^```([\w-]*)[^\n]*\n(.*?)^```", re.S | re.M)
SPAN = re.compile(r"(`+)(.+?)\1", re.S)
#: ``granclog <command>`` as a shell command (not ``granclog.store`` nor ``granclog: ...``)
COMMAND = re.compile(r"(?<![\w./-])granclog\s+([a-z][a-z-]*)(?=\s|$)")
OPTION = re.compile(r"(?<![\w/.=-])(--?[A-Za-z][\w-]*)")
#: where a shell command ends inside a code block (an escaped ``\|`` is a table's alternative)
SHELL_END = re.compile(r"&&|\|\||(?<!\\)\||;|(?<!\S)#|(?<![\\>])&(?!&)|\)|\n")
SPAN_END = re.compile(r"&&|;|(?<!\S)#")
PATH = re.compile(r"(?<![\w./~$-])((?:configs|scripts|docs|granclog|tests|\.ci)/[\w./*-]*[\w/*])")
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _strip_fences(text: str) -> str:
    return FENCE.sub("", text)


#: after a span, what makes its path history: `granclog/tradeoff.py` as of `018141e`
HISTORY = re.compile(r"\s+as of `[0-9a-f]{7,40}`")


def code_of(text: str) -> list[tuple[str, str]]:
    """Every piece of code of a Markdown text: (kind, code), kind the fence's language,
    ``"span"`` for an inline span and ``"history"`` for a span of a path as of a commit;
    a block's continued lines (``\\``) joined."""
    out = [(lang or "text", body.replace("\\\n", " ")) for lang, body in FENCE.findall(text)]
    prose = _strip_fences(text)
    out += [("history" if HISTORY.match(prose, m.end()) else "span", m.group(2))
            for m in SPAN.finditer(prose)]
    return out


def _cli():
    import click

    from granclog.cli import cli

    def names(cmd):
        return {o for p in cmd.params if isinstance(p, click.Option) for o in p.opts + p.secondary_opts}

    return names(cli), {name: names(cmd) for name, cmd in cli.commands.items()}


GROUP_OPTIONS, COMMANDS = _cli()


def cli_mistakes(kind: str, code: str) -> list[str]:
    """The unknown subcommands and options of the ``granclog`` commands in ``code``."""
    bad = []
    for m in COMMAND.finditer(code):
        sub = m.group(1)
        if sub not in COMMANDS:
            bad.append(f"granclog {sub}: no such command")
            continue
        rest = code[m.end():]
        end = (SPAN_END if kind == "span" else SHELL_END).search(rest)
        rest = rest[:end.start()] if end else rest
        for opt in OPTION.findall(rest):
            if opt not in COMMANDS[sub] | GROUP_OPTIONS:
                bad.append(f"granclog {sub} {opt}: no such option")
    return bad


def _config_keys():
    from granclog.config.schema import KEYS, SECTIONS

    return set(KEYS), set(SECTIONS)


KEYS, SECTIONS = _config_keys()
#: the sub-tables of a section (``scene.obstacle``: the keys ``scene.obstacle.*``)
SUBTABLES = {k.rsplit(".", 1)[0] for k in KEYS if k.count(".") > 1}
#: the keys that are arrays of tables (``[[scene.fixed]]``, entries of x and y)
POINT_KEYS = {k for k, v in __import__("granclog.config.schema", fromlist=["KEYS"]).KEYS.items()
              if v.kind == "points"}
DOTTED = re.compile(r"(?<![\w./-])(" + "|".join(sorted(SECTIONS)) + r")\.([A-Za-z_]\w*)")


def key_mistakes(kind: str, code: str) -> list[str]:
    """The unknown config keys in ``code``."""
    bad = []
    for section, key in DOTTED.findall(code):
        module = REPO / "granclog" / section / key
        if f"{section}.{key}" not in KEYS and f"{section}.{key}" not in SUBTABLES and not (
                module.with_suffix(".py").exists() or module.is_dir()):
            bad.append(f"{section}.{key}: no such config key")
    if kind == "toml":
        section = None
        for line in code.splitlines():
            head = re.match(r"\s*\[([\w.]+)\]\s*(#.*)?$", line)
            array = re.match(r"\s*\[\[([\w.]+)\]\]\s*(#.*)?$", line)
            item = re.match(r"\s*([A-Za-z_]\w*)\s*=", line)
            if array:
                section = array.group(1)
                if section not in POINT_KEYS:
                    bad.append(f"[[{section}]]: no such array of tables")
            elif head:
                section = head.group(1)
                if section not in SECTIONS and section not in SUBTABLES:
                    bad.append(f"[{section}]: no such config section")
            elif item:
                if section in POINT_KEYS:
                    if item.group(1) not in ("x", "y"):
                        bad.append(f"{section}: an entry has x and y only, not {item.group(1)}")
                    continue
                key = f"{section}.{item.group(1)}" if section else item.group(1)
                if key not in KEYS:
                    bad.append(f"{key}: no such config key")
    return bad


#: a path that need not exist: a command's output (``-o docs/figures/x``)
OUTPUT = re.compile(r"(?:-o|--out)[ =]$")


def _exists(path: str) -> bool:
    if "*" in path:
        return bool(list(REPO.glob(path)))
    if (REPO / path).exists():
        return True
    # a name defined in a module: tests/reference.is_at_rest
    module, _, name = path.rpartition(".")
    source = REPO / (module + ".py")
    return (bool(module) and "/" not in name and source.is_file() and re.search(
        rf"^(?:def|class)\s+{re.escape(name)}\b|^{re.escape(name)}\s*[:=]", source.read_text(encoding="utf-8"),
        re.M) is not None)


def path_mistakes(kind: str, code: str) -> list[str]:
    """The repository paths in ``code`` that do not exist (but for a command's outputs,
    and a path of history: ``kind == "history"``)."""
    bad = []
    if kind == "history":
        return bad
    for m in PATH.finditer(code):
        if OUTPUT.search(code[:m.start()]) or _exists(m.group(1)):
            continue
        bad.append(f"{m.group(1)}: no such file")
    return bad


def slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    text = _strip_fences(path.read_text(encoding="utf-8"))
    return {slug(h) for h in re.findall(r"^#+\s+(.*?)\s*#*$", text, flags=re.M)}


def link_mistakes(doc: Path, text: str) -> list[str]:
    """The relative links of ``doc`` to missing files or headings."""
    bad = []
    for target in LINK.findall(_strip_fences(text)):
        if re.match(r"[a-z]+:", target):
            continue
        file, _, anchor = target.partition("#")
        dest = (doc.parent / file).resolve() if file else doc
        if not dest.exists():
            bad.append(f"({target}): no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            bad.append(f"({target}): no such heading")
    return bad


def mistakes(doc: Path, text: str) -> list[str]:
    bad = link_mistakes(doc, text)
    for kind, code in code_of(text):
        bad += cli_mistakes(kind, code) + key_mistakes(kind, code) + path_mistakes(kind, code)
    return [f"{doc.relative_to(REPO)}: {b}" for b in bad]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_docs_name_what_exists(doc):
    assert mistakes(doc, doc.read_text(encoding="utf-8")) == []


def test_the_docs_are_read():
    """The checks see the commands, keys, paths and links the docs hold."""
    usage = (REPO / "docs" / "usage.md").read_text(encoding="utf-8")
    code = code_of(usage)
    assert any("granclog sweep" in c and "--scheduler" in c for _, c in code)
    assert any(DOTTED.search(c) for _, c in code)
    assert any(PATH.search(c) for _, c in code)
    assert LINK.search(usage)
    assert {"run", "plan", "export", "replay"} <= set(COMMANDS)
    assert "--no-plot" in COMMANDS["run"] and "--quiet" in COMMANDS["sweep"]


@pytest.mark.parametrize("planted, found", [
    ("`granclog sweep fig4 -o runs/x --cores 4`", "granclog sweep --cores: no such option"),
    ("```bash\ngranclog run fig2 \\\n  --seeds 2 -o x.h5\n```\n", "granclog run --seeds: no such option"),
    ("`granclog frobnicate x`", "granclog frobnicate: no such command"),
    ("`--set dynamics.delt=0.1`", "dynamics.delt: no such config key"),
    ("```toml\n[dynamics]\ndelt = 0.1\n```\n", "dynamics.delt: no such config key"),
    ("`scripts/no_such_script.py`", "scripts/no_such_script.py: no such file"),
    ("`tests/reference.no_such_function`", "tests/reference.no_such_function: no such file"),
    ("[the model](docs/no_such.md)", "(docs/no_such.md): no such file"),
    ("[the model](docs/model.md#no-such-heading)", "(docs/model.md#no-such-heading): no such heading"),
])
def test_a_planted_mistake_is_found(planted, found):
    assert mistakes(REPO / "README.md", planted) == [f"README.md: {found}"]


@pytest.mark.parametrize("fine", [
    "`granclog run fig2_quick -o fig2.h5 && granclog plot fig2.h5 -o figs/fig2`",
    "```bash\ngranclog info runs/x --json | grep -c rho  # --not-an-option\n```\n",
    "`granclog.store.load_run` and `granclog: compiling` and `python -m granclog`",
    "`granclog.engine.arch.find_arch`, `engine.configuration`, `hole.R=[1,2]`",
    "`granclog run --no-plot -q`, `granclog --version`",
    "`tests/reference.is_at_rest`, `docs/figures/*.png`, `granclog plot x -o docs/figures/new`",
    "with `granclog/tradeoff.py` as of `018141e`",
])
def test_what_exists_is_not_flagged(fine):
    assert mistakes(REPO / "README.md", fine) == []


def test_the_readme_lists_every_command_once():
    """The README's table of commands has one line per subcommand of ``granclog --help``."""
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    listed = re.findall(r"^\| `granclog ([a-z-]+)[ `]", readme, flags=re.M)
    assert sorted(listed) == sorted(COMMANDS)
