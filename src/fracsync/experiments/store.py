"""Output folders that are fracsync's own: one writer, a manifest of what it wrote, staging.

Every command writes into its ``--out`` folder through :func:`output_folder`, which holds the
folder's lock (:mod:`._lock`) for the whole command and keeps ``.fracsync-manifest.json``:
the kind of output (``run``, ``sweep``, ...) and the names fracsync wrote at the folder's top
level, each listed (atomically) before it is written. So fracsync never overwrites or deletes
an entry it did not write: a name that exists but is not listed is the user's and refused,
and ``--force`` (which replaces a previous run's files) refuses a folder that holds anything
unlisted, naming the first such entry, and never recurses into a folder. A folder written by
an older fracsync (no manifest) is adopted by the command that resumes it when it holds only
the names that command writes (and its markers, e.g. a sweep's ``spec.toml`` and ``runs``).

:func:`staged_output` lets ``fracsync run`` write its files into a hidden staging folder and
move them into place only when they are all written.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from .._atomic import TMP_PREFIX, write_text_atomic
from .._errors import ConfigError
from ._lock import LOCK_NAME, FolderBusy, hold

__all__ = [
    "COMPARE",
    "LOCK_NAME",
    "MANIFEST",
    "REPRODUCE",
    "RUN",
    "SWEEP",
    "TUNE",
    "FolderBusy",
    "Layout",
    "OutputFolder",
    "StateDamaged",
    "check_force",
    "output_folder",
    "staged_output",
]

#: The manifest of an output folder: its kind and the names fracsync wrote there.
MANIFEST = ".fracsync-manifest.json"
_STAGING = ".fracsync-staging"
#: The lock file of fracsync before the manifest: in an older output, adopted with it.
_OLD_LOCK = ".lock"


class StateDamaged(ConfigError):
    """A state file fracsync keeps in an output folder cannot be read (truncated, garbled)."""


@dataclass(frozen=True)
class Layout:
    """What one kind of output writes at the top level of its folder.

    Attributes
    ----------
    kind
        ``"run"``, ``"sweep"``, ``"compare"``, ``"tune"``, ``"reproduce"``.
    names
        Every name it may write.
    claims
        The names listed as soon as the folder is opened (the others when written).
    markers
        Names an older fracsync's output of this kind always holds: a folder without a
        manifest that holds them and nothing but ``names`` is adopted. Empty: never adopted.
    accepts
        Other kinds whose folders it writes into (the sweep engine into a comparison's).
    """

    kind: str
    names: frozenset[str]
    claims: tuple[str, ...] = ()
    markers: tuple[str, ...] = ()
    accepts: frozenset[str] = field(default_factory=frozenset)


def _layout(
    kind: str, names: tuple[str, ...], markers: tuple[str, ...], accepts: tuple[str, ...] = ()
) -> Layout:
    return Layout(kind, frozenset(names), names, markers, frozenset(accepts))


_RUN_FILES: tuple[str, ...] = (
    "config.toml",
    "result.npz",
    "result.json",
    "metrics.json",
    "partial.npz",
)
_RUN_FILES += ("partial.json", "states.png", "errors.png", "control.png")
_SWEEP_FILES = ("spec.toml", "runs", "summary.csv", "timing.csv")
_COMPARE_FILES: tuple[str, ...] = (
    *_SWEEP_FILES,
    "compare.toml",
    "compare.csv",
    "pairs.csv",
    "variants.csv",
)
_COMPARE_FILES += ("compare.md", "fig_compare.png", "fig_pareto.png")
_TUNE_FILES: tuple[str, ...] = (
    "study.json",
    "study.db",
    "study.db-journal",
    "study.db-wal",
    "study.db-shm",
)
_TUNE_FILES += ("trials", "heldout", "trials.csv", "tuned.toml")
_PARTS = ("example1", "table1", "example2", "example3", "table2", "noise", "claims")

#: ``fracsync run``: its files are listed when moved in from the staging folder.
RUN = Layout("run", frozenset(_RUN_FILES))
#: ``fracsync sweep`` (:func:`fracsync.experiments.sweep.run_sweep`).
SWEEP = _layout("sweep", _SWEEP_FILES, ("spec.toml", "runs"), ("compare",))
#: ``fracsync compare``: a sweep's files and the comparison's.
COMPARE = _layout("compare", _COMPARE_FILES, ("spec.toml", "runs"))
#: ``fracsync tune``: the study, its trials' and the held-out comparison's folders.
TUNE = _layout("tune", _TUNE_FILES, ("study.json",))
#: ``fracsync reproduce``: one folder per part, the run cache, the report.
REPRODUCE = _layout("reproduce", (*_PARTS, ".fracsync-cache", "report.md"), (".fracsync-cache",))


def _is_state(name: str) -> bool:
    """The lock, the manifest and a killed writer's leftovers: never the user's, never listed."""
    return name in (LOCK_NAME, MANIFEST, _STAGING) or name.startswith(
        (TMP_PREFIX, ".fracsync-probe-")
    )


def _writes(layout: Layout, name: str) -> bool:
    """Whether ``name`` is one that ``layout``'s kind writes (or an older fracsync's lock)."""
    return name in layout.names or name == _OLD_LOCK


def _entries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if not _is_state(p.name))


def _foreign(path: Path) -> ConfigError:
    return ConfigError(
        f"{path} was not written by fracsync (it is not in {path.parent / MANIFEST}); fracsync "
        "never replaces or deletes what it did not write: move it out, or choose another --out"
    )


@dataclass
class OutputFolder:
    """An output folder opened by :func:`output_folder` (held by this process).

    Attributes
    ----------
    path
        The folder.
    kind
        The manifest's kind.
    listed
        The names fracsync wrote there (the manifest's entries).
    foreign
        Entries that are not listed: the user's, never touched.
    """

    path: Path
    kind: str
    listed: set[str]
    foreign: list[str]

    def _write(self) -> None:
        text = json.dumps({"kind": self.kind, "entries": sorted(self.listed)}, indent=1)
        write_text_atomic(self.path / MANIFEST, text + "\n")

    def claim(self, *names: str) -> None:
        """List ``names`` before writing them; an unlisted entry of that name is refused."""
        new = [n for n in names if n not in self.listed]
        for n in new:
            if os.path.lexists(self.path / n):
                raise _foreign(self.path / n)
        if new:
            self.listed.update(new)
            self._write()

    def remove_listed(self) -> None:
        """Delete every listed file (``--force``); a listed folder is refused, not recursed."""
        for name in sorted(self.listed):
            p = self.path / name
            if p.is_dir() and not p.is_symlink():
                raise ConfigError(
                    f"{p} is a folder; a {self.kind}'s output holds none, so it is not deleted: "
                    "move it out, or choose another --out"
                )
        for name in sorted(self.listed):
            with contextlib.suppress(FileNotFoundError):
                (self.path / name).unlink()
        self.listed.clear()
        self._write()


def _read_manifest(folder: Path) -> dict[str, object] | None:
    """The manifest's content, ``None`` if there is none; :class:`StateDamaged` if unreadable."""
    path = folder / MANIFEST
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (ValueError, UnicodeDecodeError) as exc:
        raise StateDamaged(f"{path} is damaged ({exc})") from None
    ok = (
        isinstance(raw, dict)
        and isinstance(raw.get("kind"), str)
        and isinstance(raw.get("entries"), list)
        and all(isinstance(e, str) for e in raw["entries"])
    )
    if not ok:
        raise StateDamaged(f"{path} is damaged (not a manifest: expected kind and entries)")
    return raw


def _say(line: str) -> None:
    print(f"fracsync: {line}", file=sys.stderr)


def _open(folder: Path, layout: Layout, force: bool, say: Callable[[str], None]) -> OutputFolder:
    entries = _entries(folder)
    try:
        manifest = _read_manifest(folder)
    except StateDamaged as exc:
        if not force:
            raise StateDamaged(
                f"{exc}: it lists what fracsync wrote in this folder; --force rebuilds it "
                f"from the names a {layout.kind} writes (anything else there is refused)"
            ) from None
        foreign = [e for e in entries if not _writes(layout, e)]
        if foreign:
            raise _foreign(folder / foreign[0]) from None
        rebuilt = OutputFolder(folder, layout.kind, set(entries), [])
        rebuilt._write()
        say(f"rebuilt the damaged {folder / MANIFEST} from the names a {layout.kind} writes")
        return rebuilt
    if manifest is None:
        if not entries or not layout.markers:  # empty, or a kind that never adopts (run)
            return OutputFolder(folder, layout.kind, set(), entries)
        old_output = (
            layout.markers
            and all(m in entries for m in layout.markers)
            and all(_writes(layout, e) for e in entries)
        )
        if not old_output:
            first = next((e for e in entries if not _writes(layout, e)), entries[0])
            raise ConfigError(
                f"{folder} is not empty and has no {MANIFEST} (it holds {first}): it was not "
                f"written by fracsync, or by an older one, and fracsync writes only into an "
                "empty folder or one of its own; choose another --out"
            )
        adopted = OutputFolder(folder, layout.kind, set(entries), [])
        adopted._write()
        say(f"{folder}: the output of an older fracsync {layout.kind} (no manifest), adopted")
        return adopted
    kind = str(manifest["kind"])
    if kind != layout.kind and kind not in layout.accepts:
        raise ConfigError(
            f"{folder} holds the output of fracsync {kind}, not of a {layout.kind}; choose "
            "another --out"
        )
    listed = {str(e) for e in manifest["entries"]}  # type: ignore[attr-defined]
    foreign = [e for e in entries if e not in listed]
    if foreign and force:
        raise _foreign(folder / foreign[0])
    return OutputFolder(folder, kind, listed, foreign)


@contextlib.contextmanager
def output_folder(
    folder: str | os.PathLike[str],
    layout: Layout,
    *,
    force: bool = False,
    what: str | None = None,
    say: Callable[[str], None] = _say,
) -> Iterator[OutputFolder]:
    """Hold ``folder`` (created) as an output of ``layout``'s kind for the block.

    Parameters
    ----------
    folder
        The output folder.
    layout
        What the command writes there (:data:`RUN`, :data:`SWEEP`, ...); its ``claims`` are
        listed at once.
    force
        The command will replace what it finds: a folder that holds anything fracsync did not
        write is refused, and a damaged manifest is rebuilt (only from the layout's names).
    what
        The writer, as messages name it (default ``"fracsync <kind>"``).
    say
        Called with a line when a stale lock is taken over or a folder adopted.

    Raises
    ------
    ConfigError
        ``folder`` is a file, holds another kind of output, holds an entry fracsync did not
        write (with ``force``, or of a name it is about to write), or is not empty and was
        not written by fracsync; :class:`FolderBusy` if another process writes into it;
        :class:`StateDamaged` if its manifest is damaged (without ``force``).
    OSError
        The folder cannot be created or written (a read-only or full disk, no permission).
    """
    path = Path(folder)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"--out {str(path)!r} is a file, not a folder")
    path.mkdir(parents=True, exist_ok=True)
    with hold(path / LOCK_NAME, what or f"fracsync {layout.kind}", say=say):
        out = _open(path, layout, force, say)
        out.claim(*layout.claims)
        yield out


def check_force(folder: str | os.PathLike[str]) -> None:
    """Refuse ``--force`` on a non-empty folder without a manifest (an older fracsync's).

    Raises
    ------
    ConfigError
        Saying what to do: resume it once without ``--force`` (fracsync adopts an older
        output that holds only its own files), or choose another folder.
    """
    path = Path(folder)
    entries = _entries(path) if path.is_dir() else []
    if not entries or (path / MANIFEST).exists():
        return
    raise ConfigError(
        f"{path} has no {MANIFEST} (it holds {path / entries[0]}, ...), so fracsync cannot "
        "tell its files from yours and --force "
        "is refused: rerun once without --force (an older fracsync's output that holds only "
        "the files it writes is adopted), or choose another --out"
    )


@contextlib.contextmanager
def staged_output(
    folder: Path, *, force: bool = False, what: str = "fracsync run"
) -> Iterator[Path]:
    """A staging folder whose files replace ``folder``'s previous run when the block succeeds.

    ``folder`` is held (:func:`output_folder`) for the whole block. It must hold no previous
    run unless ``force``; with ``force`` the files fracsync listed there are removed only when
    the block ends, just before the staged files are moved in, and a folder that holds
    anything else (or has no manifest) is refused. If the block raises ``KeyboardInterrupt``
    after staging some files (a partial result saved on the way out), those are moved in the
    same way, so what was computed is kept; after any other exception (a full disk) or before
    staging anything, ``folder`` is left as it was. Either way it never holds two runs' files.

    Raises
    ------
    ConfigError
        If ``folder`` is a file, holds a previous run and ``force`` is off, holds anything
        fracsync did not write, or is being written by another process (:class:`FolderBusy`).
    """
    with output_folder(folder, RUN, force=force, what=what) as out:
        present = _entries(folder)
        foreign = [e for e in present if e not in out.listed]
        if foreign and (force or not out.listed):
            raise ConfigError(
                f"--out {str(folder)!r} is not empty and holds {folder / foreign[0]}, which "
                "fracsync did not write (it is not in its manifest); --force replaces only a "
                "previous run's files: choose another folder, or move it out yourself"
            )
        if present and not force:
            raise ConfigError(
                f"--out {str(folder)!r} is not empty ({', '.join(present[:4])}, ...); choose "
                "another folder, or pass --force to replace the previous run's files"
            )
        stage = folder / _STAGING
        shutil.rmtree(stage, ignore_errors=True)  # left by a killed run
        stage.mkdir()
        keep = False
        try:
            yield stage
            keep = True
        except KeyboardInterrupt:
            keep = True
            raise
        except OSError as exc:  # name the file the user will look for, not its staged copy
            name = str(exc.filename or "")
            if exc.errno is not None and name.startswith(str(stage) + os.sep):
                where = folder / os.path.relpath(name, stage)
                raise OSError(exc.errno, exc.strerror, str(where)) from exc
            raise
        finally:
            new = sorted(p.name for p in stage.iterdir()) if keep else []
            if new:
                out.remove_listed()
                out.claim(*new)
                for name in new:
                    os.replace(stage / name, folder / name)
            shutil.rmtree(stage, ignore_errors=True)
