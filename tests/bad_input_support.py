"""What the bad-input tables (``tests/test_bad_inputs*.py``) share: the sandbox every case
runs in, a snapshot of its tree, the analysis scripts' entry points, and the check every
case makes.

A case is ``(id, setup, code, words)``: ``setup(box, run)`` prepares the sandbox ``box``
(the working directory, holding a user's files that must survive) from the shared short
results folder ``run`` and returns the argv of ``drake-exo`` or ``(script, argv)`` for an
analysis script; the case then asserts the exit code, that every string of ``words`` is in
stderr (the option or file, the reason), that there is no traceback, and that the tree under
the sandbox is byte for byte what it was (paths, kinds, sizes, contents, link targets).
"""

import hashlib
import importlib.util
import os
import shutil
import stat
from pathlib import Path

import drake_exo.results.figures  # noqa: F401  (matplotlib's caches are set up before HOME moves)
from drake_exo.cli import main

REPO = Path(__file__).resolve().parents[1]
#: A run that starts: 0.05 s, no figures, no progress line.
TINY = ["--duration", "0.05", "--no-figures", "--quiet"]
#: Files larger than this are compared by size and modification time, not content.
_HASHED_BYTES = 1 << 20


def tree(root: Path) -> dict:
    """Every path under ``root`` (links not followed, special files never opened) with its
    kind and what identifies its content: a hash for files, the target for links."""
    out = {}
    for path in sorted(root.rglob("*")):
        st = path.lstat()
        key = str(path.relative_to(root))
        if stat.S_ISLNK(st.st_mode):
            out[key] = ("link", os.readlink(path))
        elif stat.S_ISDIR(st.st_mode):
            out[key] = ("dir",)
        elif stat.S_ISREG(st.st_mode) and st.st_size <= _HASHED_BYTES:
            out[key] = ("file", st.st_size, hashlib.sha256(path.read_bytes()).hexdigest())
        else:
            out[key] = ("other", stat.S_IFMT(st.st_mode), st.st_size, st.st_mtime_ns)
    return out


_SCRIPTS: dict = {}


def analysis(name: str):
    """The ``main`` of ``analysis/<name>.py`` (loaded once)."""
    if name not in _SCRIPTS:
        spec = importlib.util.spec_from_file_location(f"analysis_{name}",
                                                      REPO / "analysis" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _SCRIPTS[name] = module.main
    return _SCRIPTS[name]


def make_sandbox(tmp_path: Path, monkeypatch) -> Path:
    """The working directory, with files of a user that must survive every case; HOME
    points into it (so ``--out ~`` cannot reach the real one)."""
    box = tmp_path / "box"
    (box / "mine").mkdir(parents=True)
    (box / "mine" / "thesis.tex").write_text("precious\n")
    (box / "notes.txt").write_text("precious\n")
    (box / "home").mkdir()
    (box / "home" / ".bashrc").write_text("precious\n")
    monkeypatch.setenv("HOME", str(box / "home"))
    monkeypatch.chdir(box)
    return box


def write(box: Path, name: str, data) -> str:
    """Writes ``data`` (text or bytes) to ``box/name``; returns the path."""
    path = box / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return str(path)


def copy_run(src: Path, dst: Path) -> Path:
    """A copy of the results folder ``src`` (without its verification report)."""
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("verification"))
    return dst


def link(box: Path, name: str, target) -> str:
    """A symbolic link ``box/name`` -> ``target``; returns its path."""
    path = box / name
    path.symlink_to(target)
    return str(path)


def run_entry(argv) -> int:
    """Runs ``drake-exo argv`` or ``(script, argv)`` in-process; returns the exit code."""
    if isinstance(argv, tuple):
        script, args = argv
        try:
            return analysis(script)(args)
        except SystemExit as e:  # argparse's usage errors, as the shell would see them
            return e.code if isinstance(e.code, int) else 2
    return main(argv)


def check_case(setup, code: int, words, box: Path, run: Path, capsys) -> str:
    """Runs one case (module docstring) and returns its stderr."""
    argv = setup(box, run)
    before = tree(box)
    got = run_entry(argv)
    captured = capsys.readouterr()
    err = captured.err
    assert got == code, err + captured.out
    assert "Traceback" not in err, err
    message = [line for line in err.splitlines() if "error" in line or "failed" in line]
    assert message, err
    for word in words:
        assert word in err, (word, err)
    assert tree(box) == before  # nothing written, replaced or deleted; no staging left
    return err
