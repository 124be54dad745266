"""Every documented example runs as written.

For each page of ``PAGES`` and ``OTHER_PAGES`` (``SLOW_PAGES`` with ``-m slow``) the
```python blocks are executed in order, in one fresh namespace per page, in a temporary working
directory, with ``MPLBACKEND=Agg`` and ``docs/examples`` on ``sys.path``. Two HTML comments on
the line just before a fence change that:

``<!-- notest -->``
    the block is not executed (only for blocks that cannot run here, e.g. needing a cluster);
``<!-- file: PATH -->``
    the block is the content of a file: ``docs/...`` paths must match the file in the
    repository, other paths are written into the working directory (the tutorial's TOML).
``<!-- output -->``
    the block is what the python block before it prints, and must equal its standard output
    (so a page never shows numbers that the code no longer prints).

The tutorial's TOML is then run through ``fracsync.cli.main(["run", ...])`` and must give the
metrics its Python blocks computed. ``docs/cli.md`` must list every flag of the parser and
every field of ``ControllerConfig`` with its default.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "docs" / "examples"
PAGES = ("README.md", "docs/index.md", "docs/method.md", "docs/tutorial.md", "docs/cli.md")
#: Pages of other parts of the guide whose examples run as written (memory.md and sweeps.md show
#: fragments: an undefined ``rhs``, a ``study.toml`` of the reader's).
OTHER_PAGES = (
    "docs/solver.md",
    "docs/fuzzy.md",
    "docs/eha.md",
    "docs/compare.md",
    "docs/deploy.md",
)
#: Pages whose examples take minutes (10 s closed loops): run with ``-m slow``.
SLOW_PAGES = ("docs/baselines.md",)

_FENCE = re.compile(r"^```(\w*)\s*$")
_MARK = re.compile(r"^<!--\s*(notest|output|file:\s*(\S+))\s*-->\s*$")


@dataclass(frozen=True)
class Block:
    lang: str
    code: str
    line: int  # 1-based line of the first code line
    notest: bool
    file: str | None
    output: bool = False


def blocks(page: str) -> list[Block]:
    """The fenced blocks of ``page`` with their markers."""
    lines = (ROOT / page).read_text().splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if m is None or not m.group(1):
            i += 1
            continue
        mark = _MARK.match(lines[i - 1]) if i > 0 else None
        j = i + 1
        while j < len(lines) and lines[j].strip() != "```":
            j += 1
        assert j < len(lines), f"{page}:{i + 1}: unclosed code fence"
        out.append(
            Block(
                lang=m.group(1),
                code="\n".join(lines[i + 1 : j]) + "\n",
                line=i + 2,
                notest=mark is not None and mark.group(1) == "notest",
                file=mark.group(2) if mark is not None else None,
                output=mark is not None and mark.group(1) == "output",
            )
        )
        i = j + 1
    return out


def run_page(page: str) -> dict[str, Any]:
    """Execute the python blocks of ``page`` in one namespace; tracebacks name page:line."""
    ns: dict[str, Any] = {"__name__": f"docs_{Path(page).stem}"}
    printed: str | None = None
    for b in blocks(page):
        if b.output:
            assert printed is not None, f"{page}:{b.line}: an output block needs a python block"
            shown = [line.rstrip() for line in b.code.rstrip("\n").splitlines()]
            got = [line.rstrip() for line in printed.rstrip("\n").splitlines()]
            assert got == shown, (
                f"{page}:{b.line}: the page shows\n" + "\n".join(shown) + "\nbut the code "
                "prints\n" + "\n".join(got)
            )
            printed = None
            continue
        if b.file is not None:
            if b.file.startswith("docs/"):
                assert b.code == (ROOT / b.file).read_text(), (
                    f"{page}:{b.line}: the block differs from {b.file}"
                )
            else:
                Path(b.file).write_text(b.code)
            continue
        if b.lang != "python" or b.notest:
            continue
        # pad so that line numbers in a traceback are those of the page
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            exec(compile("\n" * (b.line - 1) + b.code, page, "exec"), ns)
        printed = buf.getvalue()
        sys.stdout.write(printed)
    return ns


@pytest.fixture(autouse=True)
def _sandbox(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Any:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.syspath_prepend(str(EXAMPLES))
    yield
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")


@pytest.mark.parametrize("page", [p for p in PAGES if p != "docs/tutorial.md"] + list(OTHER_PAGES))
def test_page_examples_run(page: str) -> None:
    assert (ROOT / page).exists(), f"{page} is missing"
    run_page(page)


@pytest.mark.slow
@pytest.mark.parametrize("page", SLOW_PAGES)
def test_slow_page_examples_run(page: str) -> None:
    run_page(page)


def test_tutorial_python_and_toml_agree(tmp_path: Path) -> None:
    from fracsync.cli import main

    ns = run_page("docs/tutorial.md")
    for name in ("states.png", "errors.png", "control.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert main(["run", "my_chen.toml", "--out", "out"]) == 0
    out = tmp_path / "out"
    for name in ("config.toml", "result.npz", "result.json", "metrics.json", "states.png"):
        assert (out / name).exists(), name
    from_cli = json.loads((out / "metrics.json").read_text())
    from_python = ns["m"]
    assert set(from_cli) == set(from_python)
    for key, value in from_python.items():
        assert from_cli[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    assert all(from_cli[f"max_e{i}"] < 0.1 for i in (1, 2, 3))


def test_marked_files_exist() -> None:
    for page in PAGES:
        for b in blocks(page):
            if b.file is not None and b.file.startswith("docs/"):
                assert (ROOT / b.file).exists(), f"{page}:{b.line}: {b.file} is missing"


def test_cli_page_lists_every_flag() -> None:
    import argparse

    from fracsync.cli import _build_parser

    text = (ROOT / "docs" / "cli.md").read_text()
    parser = _build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        assert f"fracsync {name}" in text, name
        for action in p._actions:
            for opt in action.option_strings:
                if opt not in ("-h", "--help"):
                    assert f"`{opt}" in text, f"{name} {opt} is not documented in docs/cli.md"


def test_cli_page_lists_every_controller_field() -> None:
    """Every leaf of ControllerConfig's tree, in the table of its part, with its default."""
    from fracsync.control.config import F_NETWORK, PSI_NETWORK, declared_defaults
    from fracsync.experiments.registry import iter_leaves

    text = (ROOT / "docs" / "cli.md").read_text().split("### `[controller]`", 1)[1]
    sections = re.split(r"^#### ", text, flags=re.M)

    def rows(title: str) -> dict[str, str]:
        body = next(s for s in sections if s.startswith(title))
        cells = re.finditer(r"^\| `(\w+)` \| [^|]+ \| ([^|]*) \|", body, re.M)
        return {m.group(1): m.group(2).strip().strip("`") for m in cells}

    networks = rows("The network tables")
    for path, default in iter_leaves(declared_defaults()):
        *parents, name = path.split(".")
        if parents and parents[-1] == "network":
            assert name in networks, f"network field {name} is not in docs/cli.md"
            if name in ("centers", "sigma", "input_sigma"):
                for spec in (F_NETWORK, PSI_NETWORK):
                    assert _toml_repr(getattr(spec, name)) in networks[name], name
                continue
        else:
            table = "`[controller" + "".join(f".{p}" for p in parents) + "]`"
            got = rows(table)
            assert name in got, f"controller field {path} is not in docs/cli.md {table}"
            default = None if name in ("channel", "state_dim") else default
        assert (networks if parents and parents[-1] == "network" else got)[name] == _toml_repr(
            default
        ), f"docs/cli.md gives {path} = {got.get(name)}, the dataclass {_toml_repr(default)}"


def _toml_repr(v: Any) -> str:
    if v is None:
        return "unset"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple):
        return "[" + ", ".join(_toml_repr(x) for x in v) + "]"
    return repr(v)


def test_cli_page_lists_every_config_table_and_run_key() -> None:
    from fracsync.experiments.closedloop import _BASELINES
    from fracsync.experiments.config import EXAMPLES as _EXAMPLES
    from fracsync.experiments.config import example_config

    text = (ROOT / "docs" / "cli.md").read_text()
    for name in _EXAMPLES:
        assert f'`"{name}"`' in text, f"base experiment {name!r} is not documented"
        config = example_config(name)
        for table, value in config.items():
            assert f"`[{table}]`" in text, f"table [{table}] is not documented in docs/cli.md"
            if isinstance(value, dict) and "params" in value:
                assert f"`[{table}.params]`" in text or "`[*.params]`" in text, table
        for key in config["run"]:
            assert f"| `{key}` |" in text, f"run.{key} is not documented in docs/cli.md"
    for kind in (*_BASELINES, "synchronizing", "channels", "channel"):
        assert f'`"{kind}"`' in text, f"controller kind {kind!r} is not documented"


def test_cli_page_lists_every_reference_kind_and_named_factory() -> None:
    from fracsync.experiments import closedloop

    text = (ROOT / "docs" / "cli.md").read_text()
    kinds = ("master", "square", "sinusoid", *getattr(closedloop, "_SIGNALS", {}))
    for name in (*kinds, *getattr(closedloop, "_FACTORIES", {})):
        assert f'`"{name}"`' in text, f"{name!r} is not documented in docs/cli.md"


@pytest.mark.parametrize("page", PAGES)
def test_tables_have_as_many_cells_as_their_header(page: str) -> None:
    """A ``|`` inside a cell (even in backticks) splits it: write ``abs(x)`` instead."""
    header = None
    for i, line in enumerate((ROOT / page).read_text().splitlines(), 1):
        if not line.startswith("|"):
            header = None
            continue
        cells = len(line.replace("\\|", "").split("|")) - 2
        if header is None:
            header = cells
        assert cells == header, f"{page}:{i}: {cells} cells, the header has {header}"


def test_cli_page_lists_every_reproduce_target() -> None:
    from fracsync.experiments.reproduce import TARGETS

    text = (ROOT / "docs" / "cli.md").read_text()
    for target in TARGETS:
        assert f"| `{target}` |" in text, f"reproduce target {target!r} is not in docs/cli.md"


@pytest.mark.parametrize("page", PAGES)
def test_relative_links_resolve(page: str) -> None:
    text = (ROOT / page).read_text()
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if "://" in target:
            continue
        assert (ROOT / page).parent.joinpath(target).exists(), f"{page}: broken link {target}"


def _shown_messages(page: str, first: str) -> list[str]:
    """The messages of the ```text block of ``page`` that starts with ``first`` (wrapped lines
    joined: a line that does not start with the file name continues the one before)."""
    block = next(b for b in blocks(page) if b.lang == "text" and b.code.startswith(first))
    prefix = first.split(":", 1)[0] + ":"
    messages: list[str] = []
    for line in block.code.splitlines():
        if line.startswith(prefix) or not messages:
            messages.append(line.strip())
        else:
            messages[-1] += " " + line.strip()
    return messages


def _matches(shown: str, actual: str) -> bool:
    """``actual`` is ``shown``, where a ``...`` in ``shown`` stands for anything."""
    pattern = ".*".join(re.escape(part) for part in shown.split("..."))
    return re.fullmatch(pattern, actual.strip(), re.S) is not None


def test_cli_page_error_messages_are_what_run_prints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from fracsync.cli import main

    shown = _shown_messages("docs/cli.md", "my.toml: key 'controller.estimator.gama'")
    got = []
    for body in (
        "[controller.estimator]\ngama = 1.0\n",
        "[controller.predictor.printed]\nNp = 10.0\n",
        "[controller]\ngamma = 1.0\n",
    ):
        (tmp_path / "my.toml").write_text(body)
        assert main(["run", "my.toml", "--out", "out"]) == 2
        got.append(capsys.readouterr().err.removeprefix("fracsync: error: ").strip())
    assert len(shown) == len(got)
    for s, g in zip(shown, got, strict=True):
        assert _matches(s, g), f"docs/cli.md shows {s!r}, run prints {g!r}"
    assert not (tmp_path / "out").exists()  # refused before writing anything


def test_sweeps_page_error_messages_are_what_load_spec_raises(tmp_path: Path) -> None:
    from fracsync import ConfigError
    from fracsync.experiments.sweep import load_spec

    shown = _shown_messages("docs/sweeps.md", "study.toml: key 'grid.taux'")
    specs = (
        "[grid]\ntaux = [1.0]\n",
        "[grid]\ntau = []\n",
        "[random]\nn = 2\nnoise = { normal = [0, 1] }\n",
    )
    got = []
    for body in specs:
        head = 'experiment = "toy_relaxation"\nroot_seed = 0\n'
        (tmp_path / "study.toml").write_text(head + body)
        with pytest.raises(ConfigError) as exc:
            load_spec(tmp_path / "study.toml")
        got.append(str(exc.value).replace(str(tmp_path) + "/", ""))
    assert len(shown) == len(got)
    for s, g in zip(shown, got, strict=True):
        assert _matches(" ".join(s.split()), " ".join(g.split())), f"shown {s!r}, raised {g!r}"
