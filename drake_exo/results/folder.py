"""Output folders and files that never destroy anything but our own earlier output of the
same kind.

Every folder drake_exo writes (``simulate``, ``verify --out``, the analysis scripts, campaigns)
goes through ``StagedFolder``: the files are written into a hidden staging sibling
``.NAME.partial-HOST-PID-XXXX`` and renamed into place by ``commit``, so an interrupted or
failed run never leaves a folder that looks finished. A finished folder carries the
``MARKER`` file, which records its *kind* ("results", "verification", "campaign",
"baselines", ...). The rules for the target, as ``git clone`` and ``cmake`` users expect:

- ``''`` is refused (it is what ``--out "$OUTDIR"`` gives with an unset variable), and so is
  the current folder, any folder above it, the home folder and the filesystem root;
- symbolic links in or as the target are resolved and the rules apply to what they point
  to; a link to nothing, a loop of links and an unknown ``~user`` are refused;
- an existing file is refused;
- an existing folder is replaced only if it is empty, or if it is an earlier output folder
  of ours *of the same kind* and ``overwrite`` is set (``--overwrite``): a results folder is
  never replaced by a verification report, nor a campaign by results;
- anything else that exists is refused, untouched.

Folders filled progressively and resumed later (a campaign streaming one record per run) use
``claim_output_folder`` instead: same rules, the folder is created and marked at once, and
``resume`` accepts an earlier folder of the same kind. ``check_claim`` applies the rules
without creating anything, so a command can refuse before it starts any work.

Commands that write one file (``replay``, ``diagram``) use ``check_output_file`` and
``write_output_file``: the file carries a marker of its own (an HTML or XML comment, a PNG
text chunk), is written to a hidden sibling and renamed into place, and replaces an existing
file only if that is an earlier output of ours of the same kind, or with ``overwrite``.

A staging folder left behind by a killed process (SIGKILL, a crash) is removed by the next
run that writes next to it, once its process is gone; one this code cannot attribute (no
staging marker, another host) is named in a warning instead.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import stat
import struct
import sys
import tempfile
import zlib
from pathlib import Path

from drake_exo import __version__
from drake_exo.config_io import COMMAND_LINE, ConfigError

__all__ = ["FILE_MARKER", "MARKER", "STAGING_MARKER", "StagedFolder", "check_claim",
           "check_output_file", "check_output_folder", "claim_output_folder", "file_kind",
           "read_marker", "remove_stale_staging", "write_output_file"]

#: The file that marks a finished output folder of ours (JSON: writer, kind, version).
MARKER = ".drake_exo"
#: The file that marks a staging folder of ours (JSON: host, pid).
STAGING_MARKER = ".drake_exo_staging"
_STAGING_TAGS = (".partial-", ".old-")
#: The tag of the marker inside an output file of ours (``file_kind``).
FILE_MARKER = "drake_exo-output"
#: How much of a file ``file_kind`` reads to find its marker [bytes].
_FILE_MARKER_SPAN = 4096


def read_marker(folder: Path) -> dict | None:
    """The marker of ``folder`` if it is an output folder of ours, else None."""
    try:
        data = json.loads((Path(folder) / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("written_by") == "drake_exo" else None


def _refuse(option: str, reason: str) -> ConfigError:
    return ConfigError(COMMAND_LINE, option, reason)


def _why(error: OSError) -> str:
    """What an OSError of creating a folder or file means, in words."""
    if isinstance(error, (FileExistsError, NotADirectoryError)):
        return "a part of the path is a file, not a folder"
    return error.strerror or str(error)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _resolve(out: str | Path, option: str) -> Path:
    """``out`` with ``~`` expanded and every symbolic link resolved; ConfigError naming
    ``option`` for '', an unknown ``~user``, a loop of links and a link to nothing."""
    text = str(out)
    if text.strip() == "":
        raise _refuse(option, "is empty (an unset variable?); name a new folder")
    try:
        expanded = Path(out).expanduser()
    except RuntimeError as e:  # ~nosuchuser
        raise _refuse(option, f"{text}: cannot expand '~' ({e}); name the folder "
                              "another way") from None
    try:
        path = expanded.resolve()
    except (RuntimeError, OSError) as e:  # a loop of symbolic links
        raise _refuse(option, f"{text}: its symbolic links cannot be resolved ({e}); name a "
                              "new folder") from None
    if os.path.islink(expanded) and not os.path.exists(expanded):
        raise _refuse(option, f"{text} is a symbolic link to {os.readlink(expanded)}, which "
                              "does not exist; name the target itself, or a new folder")
    return path


def _location(out: str | Path, option: str) -> Path:
    """The resolved target, refusing '', the current folder and those above it, the home
    folder, the root and an existing non-folder."""
    path = _resolve(out, option)
    cwd, home = Path.cwd().resolve(), Path.home().resolve()
    if path == cwd or path in cwd.parents:
        raise _refuse(option, f"{out!s} is the current folder or one above it; results "
                              "would replace it: name a new folder")
    if path == home or path == Path(path.anchor):
        raise _refuse(option, f"{out!s} is the home folder or the filesystem root; name a "
                              "new folder")
    if os.path.lexists(path) and not path.is_dir():
        raise _refuse(option, f"{out!s} exists and is not a folder; it is left untouched: "
                              "name a new folder")
    return path


def _is_empty(path: Path, option: str) -> bool:
    try:
        return not any(path.iterdir())
    except OSError as e:
        raise _refuse(option, f"cannot read {path}: {e.strerror or e}") from None


def _foreign(path: Path, option: str) -> ConfigError:
    return _refuse(option, f"{path} is a folder holding files not written by drake-exo (no "
                           f"{MARKER} marker); it is left untouched: name a new or empty "
                           "folder")


def _other_kind(path: Path, found: str | None, kind: str, option: str) -> ConfigError:
    return _refuse(option, f"{path} holds an earlier {found or 'unknown'} output of drake-exo, "
                           f"not a {kind} one; it is left untouched (--overwrite replaces only "
                           f"an earlier {kind} folder): name a new folder")


def check_output_folder(out: str | Path, overwrite: bool = False, option: str = "--out", *,
                        kind: str) -> Path:
    """The resolved target for an output folder of ``kind``, or ConfigError naming
    ``option`` if writing it could destroy anything that is not an earlier output folder of
    ours of that kind (module docstring)."""
    path = _location(out, option)
    if path.is_dir() and not _is_empty(path, option):
        marker = read_marker(path)
        if marker is None:
            raise _foreign(path, option)
        if marker.get("kind") != kind:
            raise _other_kind(path, marker.get("kind"), kind, option)
        if not overwrite:
            raise _refuse(option, f"{path} holds earlier {kind} output; pass --overwrite to "
                                  "replace it")
    return path


def _write_marker(folder: Path, kind: str) -> None:
    (folder / MARKER).write_text(json.dumps(dict(
        written_by="drake_exo", kind=kind, version=__version__)), encoding="utf-8")


def check_claim(out: str | Path, kind: str, *, overwrite: bool = False, resume: bool = False,
                option: str = "--out") -> Path:
    """The rules of ``claim_output_folder`` without creating anything: the resolved target,
    or ConfigError naming ``option``. An earlier folder of ``kind`` is accepted with
    ``resume`` (continued) or ``overwrite`` (replaced); a folder of another kind never."""
    path = _location(out, option)
    if path.is_dir() and not _is_empty(path, option):
        marker = read_marker(path)
        if marker is None:
            raise _foreign(path, option)
        if marker.get("kind") != kind:
            raise _refuse(option, f"{path} holds an earlier {marker.get('kind') or 'unknown'} "
                                  f"output of drake-exo, not a {kind} folder: it can be "
                                  "neither resumed nor replaced; name a new folder")
        if not (resume or overwrite):
            raise _refuse(option, f"{path} holds an earlier {kind} folder; pass --resume to "
                                  "continue it or --overwrite to replace it")
    return path


def claim_output_folder(out: str | Path, kind: str, *, overwrite: bool = False,
                        resume: bool = False, option: str = "--out") -> Path:
    """For folders filled progressively and resumable (campaigns streaming one record per
    run), where staging the whole folder is not wanted: the rules of ``check_claim``, then
    the folder is created (or emptied, with ``overwrite`` and without ``resume``) and marked
    at once. ``resume`` continues an earlier folder of the same ``kind`` as it is. Returns
    the resolved folder."""
    path = check_claim(out, kind, overwrite=overwrite, resume=resume, option=option)
    if resume and read_marker(path) is not None:
        return path
    try:
        if path.is_dir() and not _is_empty(path, option):  # ours, of this kind: overwrite
            trash = Path(tempfile.mkdtemp(prefix=f".{path.name}.old-{socket.gethostname()}-"
                                          f"{os.getpid()}-", dir=path.parent))
            os.replace(path, trash / path.name)
            shutil.rmtree(trash, ignore_errors=True)
        path.mkdir(parents=True, exist_ok=True)
        _write_marker(path, kind)
    except OSError as e:
        raise OSError(f"cannot write to {path} ({option}): {_why(e)}") from None
    return path


# -- output files -----------------------------------------------------------------------------

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_TEXT_MARKER = re.compile(rb"<!-- " + FILE_MARKER.encode() + rb" kind=([A-Za-z0-9_]+)")


def _marker_line(kind: str) -> str:
    return f"{FILE_MARKER} kind={kind} version={__version__}"


def _png_chunks(data: bytes):
    """(type, payload) of each chunk of a PNG file, up to its first image data."""
    offset = len(_PNG_SIGNATURE)
    while offset + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[offset:offset + 8])
        yield kind, data[offset + 8:offset + 8 + length]
        if kind == b"IDAT":
            return
        offset += 12 + length


def file_kind(path: str | Path) -> str | None:
    """The kind of an output file of ours ("replay", "diagram"), read from its marker (an
    HTML/XML comment near its start, or a PNG text chunk before the image data); None for a
    file without one, or anything that is not a readable regular file."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return None
        with open(path, "rb") as f:
            head = f.read(_FILE_MARKER_SPAN)
            if head.startswith(_PNG_SIGNATURE):
                head += f.read(1 << 16)  # the chunks before the image data
    except OSError:
        return None
    if head.startswith(_PNG_SIGNATURE):
        for kind, payload in _png_chunks(head):
            key, _, text = payload.partition(b"\0")
            if kind == b"tEXt" and key == FILE_MARKER.encode():
                match = re.match(rb"kind=([A-Za-z0-9_]+)", text)
                return match.group(1).decode() if match else None
        return None
    match = _TEXT_MARKER.search(head)
    return match.group(1).decode() if match else None


def check_output_file(out: str | Path, kind: str, suffixes: tuple[str, ...], *,
                      overwrite: bool = False, option: str = "--out",
                      what: str = "the output") -> Path:
    """The resolved path of an output file of ``kind``: named with one of ``suffixes``
    (which picks the format), not a folder nor a special file; an existing file only if it
    is an earlier output of ours of ``kind``, or with ``overwrite``. Raises ConfigError
    naming ``option``."""
    names = " or ".join(f"FILE{suffix}" for suffix in suffixes)
    text = str(out)
    if text.strip() == "" or Path(text).suffix not in suffixes:
        raise _refuse(option, f"{text!r}: {what} is written as {names}")
    path = _resolve(out, option)
    if os.path.islink(Path(text).expanduser()):
        text = f"{text} (a link to {path})"
    if path.is_dir():
        raise _refuse(option, f"{text} is a folder; name a {names}")
    if os.path.lexists(path):
        mode = os.stat(path).st_mode
        if not stat.S_ISREG(mode):
            what_it_is = ("a FIFO" if stat.S_ISFIFO(mode) else "a device" if
                          stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "not a regular file")
            raise _refuse(option, f"{text} is {what_it_is}; it is left untouched: name a "
                                  f"new {names}")
        if file_kind(path) != kind and not overwrite:
            raise _refuse(option, f"{text} exists and is not an earlier {kind} written by "
                                  "drake-exo; it is left untouched: pass --overwrite to "
                                  "replace it, or name a new file")
    return path


def _with_marker(data: bytes | str, kind: str) -> bytes:
    """``data`` with the marker of ``file_kind``: a PNG text chunk after the header, else a
    comment after the document's first declaration (<!DOCTYPE html>, <?xml ...?>)."""
    if isinstance(data, bytes) and data.startswith(_PNG_SIGNATURE):
        payload = FILE_MARKER.encode() + b"\0" + _marker_line(kind)[len(FILE_MARKER) + 1:].encode()
        chunk = (struct.pack(">I", len(payload)) + b"tEXt" + payload
                 + struct.pack(">I", zlib.crc32(b"tEXt" + payload)))
        end_of_header = len(_PNG_SIGNATURE) + 8 + 13 + 4  # the IHDR chunk
        return data[:end_of_header] + chunk + data[end_of_header:]
    text = data.decode("utf-8") if isinstance(data, bytes) else data
    comment = f"<!-- {_marker_line(kind)} -->\n"
    match = re.match(r"\s*(<\?xml[^>]*\?>|<!DOCTYPE[^>]*>)\s*\n?", text, re.IGNORECASE)
    if match:
        text = text[:match.end()] + ("" if text[match.end() - 1] == "\n" else "\n") \
            + comment + text[match.end():]
    else:
        text = comment + text
    return text.encode("utf-8")


def write_output_file(out: str | Path, data: bytes | str, kind: str, *,
                      overwrite: bool = False, option: str = "--out") -> Path:
    """Writes ``data`` (text, or PNG bytes) with the marker of ``kind`` to ``out``
    atomically (a hidden sibling renamed into place), after checking ``out`` again with
    ``check_output_file`` (it may have appeared meanwhile). Returns the resolved path; an
    OSError names ``out`` and ``option``, never the temporary file."""
    path = check_output_file(out, kind, (Path(str(out)).suffix,), overwrite=overwrite,
                             option=option)
    content = _with_marker(data, kind)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            f.write(content)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 would differ from other outputs
        os.replace(tmp, path)
    except BaseException as e:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError):
            raise OSError(f"cannot write {out} ({option}): {_why(e)}") from None
        raise
    return path


def _alive(host: str, pid: int) -> bool:
    if host != socket.gethostname():
        return True  # cannot tell: keep it
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # exists, another user's
    return True


def remove_stale_staging(parent: Path) -> list[Path]:
    """Removes staging folders of ours in ``parent`` whose process is gone; warns about
    staging-looking folders it cannot attribute. Returns the removed paths."""
    removed = []
    try:
        candidates = [p for p in Path(parent).iterdir()
                      if p.name.startswith(".") and any(t in p.name for t in _STAGING_TAGS)
                      and p.is_dir() and not p.is_symlink()]
    except OSError:
        return removed
    for path in candidates:
        try:
            info = json.loads((path / STAGING_MARKER).read_text(encoding="utf-8"))
            host, pid = str(info["host"]), int(info["pid"])
        except (OSError, ValueError, KeyError, TypeError):
            print(f"drake-exo: note: {path} looks like a staging folder left by an interrupted "
                  "run of an older drake-exo; remove it if no run is writing there",
                  file=sys.stderr)
            continue
        if not _alive(host, pid):
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
            print(f"drake-exo: removed {path}, left by an interrupted run (process {pid})",
                  file=sys.stderr)
    return removed


class StagedFolder:
    """A folder written in a hidden staging sibling and renamed into place on ``commit``;
    as a context manager, committed at the end of the block or removed if it raises.

    Construction checks the target (``check_output_folder``) and creates the staging folder,
    so a refused or unwritable destination fails before any work starts.
    """

    def __init__(self, out: str | Path, kind: str, overwrite: bool = False,
                 option: str = "--out"):
        self.kind, self.overwrite, self.option = kind, overwrite, option
        self.out = check_output_folder(out, overwrite, option, kind=kind)
        host = socket.gethostname()
        try:
            self.out.parent.mkdir(parents=True, exist_ok=True)
            remove_stale_staging(self.out.parent)
            self.staging = Path(tempfile.mkdtemp(
                prefix=f".{self.out.name}.partial-{host}-{os.getpid()}-", dir=self.out.parent))
            (self.staging / STAGING_MARKER).write_text(
                json.dumps(dict(host=host, pid=os.getpid())), encoding="utf-8")
        except OSError as e:
            raise OSError(f"cannot write results to {self.out} ({option}): {_why(e)}"
                          ) from None
        self._done = False

    @property
    def path(self) -> Path:
        """Where to write the files now (the staging folder)."""
        return self.staging

    def __enter__(self) -> StagedFolder:
        return self

    def __exit__(self, kind, error, traceback) -> None:
        """Commits when the block ends normally; removes the staging folder when it raises
        (an interrupt included), leaving the target as it was."""
        if kind is None:
            self.commit()
        else:
            self.abort()

    def commit(self) -> Path:
        """Marks the staging folder as ours and renames it to the target, replacing an empty
        folder or (with ``overwrite``) an earlier output folder of ours. On any failure the
        staging folder is removed and the target is left as it was."""
        try:
            # The target may have changed meanwhile.
            check_output_folder(self.out, self.overwrite, self.option, kind=self.kind)
            (self.staging / STAGING_MARKER).unlink(missing_ok=True)
            _write_marker(self.staging, self.kind)
            os.chmod(self.staging, 0o777 & ~_umask())  # mkdtemp's 0700: as a mkdir gives
            if self.out.exists():
                self._replace_existing()
            else:
                os.replace(self.staging, self.out)
        except BaseException as e:
            self.abort()
            if isinstance(e, OSError):
                raise OSError(f"cannot move the output into place at {self.out} "
                              f"({self.option}): {_why(e)}") from None
            raise
        self._done = True
        return self.out

    def _replace_existing(self) -> None:
        host = socket.gethostname()
        trash = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.old-{host}-{os.getpid()}-",
                                      dir=self.out.parent))
        (trash / STAGING_MARKER).write_text(json.dumps(dict(host=host, pid=os.getpid())),
                                            encoding="utf-8")
        old = trash / self.out.name
        try:
            os.replace(self.out, old)
        except OSError:
            shutil.rmtree(trash, ignore_errors=True)
            raise
        try:
            os.replace(self.staging, self.out)
        except BaseException:
            os.replace(old, self.out)  # put the earlier folder back
            shutil.rmtree(trash, ignore_errors=True)
            raise
        shutil.rmtree(trash, ignore_errors=True)

    def abort(self) -> None:
        """Removes the staging folder (the target is untouched)."""
        if not self._done:
            shutil.rmtree(self.staging, ignore_errors=True)
