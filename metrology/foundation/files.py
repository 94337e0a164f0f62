"""The foundation under every module that touches a file: the one error, the guarded read, the writes.

:class:`InputError` is the one error for bad input (exit 3); :func:`read_input` is how every input file
is read (refusing devices, folders, empty and oversized files, with one line naming the file).
Two calls carry SPEC §7's output rules for every command:

* :func:`check_output` runs before any work starts and refuses a target that could not be
  written (missing folder, a folder, a read-only file, a folder without write permission, a plot
  name whose extension is not png/pdf/svg) with an :class:`InputError` naming the
  target, so no fit or training is spent on a result that could not be kept;
  :func:`check_output_folder` does the same for an output folder.
* :func:`write_output` writes the finished bytes: ``-`` is stdout; a FIFO, a character device or
  ``/dev/stdout`` is opened and written into (never replaced by a regular file); a symlink is
  followed and its target replaced, the link kept; a regular file is written to a temporary file
  in its folder, fsync'ed, then renamed over the target (whole or not at all), keeping the mode
  of the file it replaces.

:func:`render_figure` / :func:`save_figure` are the one figure saver of both plot modules: the
format is the one the file name's extension names, with fixed metadata so the same figure gives
the same bytes.
"""

from __future__ import annotations

import io
import json
import os
import re
import stat
import sys
import tempfile
from pathlib import Path

from metrology.foundation.installed import package_version
from metrology.foundation.memory import unaffordable_read_because

__all__ = [
    "InputError",
    "read_input",
    "withdraw_output",
    "UTF8_BOM",
    "strip_bom",
    "read_text_input",
    "STDOUT",
    "PLOT_FORMATS",
    "check_output",
    "check_output_folder",
    "write_output",
    "atomic_write_bytes",
    "atomic_write_text",
    "plot_format",
    "render_figure",
    "save_figure",
    "package_version",
]

#: The target name that means standard output.
STDOUT = "-"

#: Figure formats a ``--plot`` target may name by its extension.
PLOT_FORMATS = ("png", "pdf", "svg")

# Metadata fields matplotlib would fill with the version or the time; dropped so bytes repeat.
_FIXED_METADATA = {
    "png": {"Software": None},
    "pdf": {"Creator": None, "Producer": None, "CreationDate": None},
    "svg": {"Creator": None, "Date": None},
}

# Names that reach an already open stream of this process: written into, never resolved.
_OPEN_STREAM = re.compile(r"^/(dev/(stdout|stderr|fd/\d+)|proc/(self|\d+)/fd/\d+)$")


class InputError(ValueError):
    """Input unreadable or invalid (also an output that cannot be written).

    ``str(err)`` is a single line starting with the file name (or, for a non-file input, the
    field name), e.g. ``"inner.ply: no finite points"``. The CLI turns it into exit code 3.
    """

    def __init__(self, message: str) -> None:
        # One line, always: a multi-line message would break the CLI's one-line error contract.
        super().__init__(" ".join(str(message).split()))


#: Largest input file read (a 1M-point binary PLY is 24 MB): a device or a runaway pipe is stopped here.
MAX_INPUT_BYTES = 2 * 1024**3


def read_input(path: str | os.PathLike, what: str) -> bytes:
    """The bytes of an input file, or an :class:`InputError` naming it and saying why not.

    Refused: a missing file, a folder, a device (``/dev/zero`` would be read forever), a file that
    cannot be read (permission), an empty one, one over :data:`MAX_INPUT_BYTES`. A FIFO (a shell's
    process substitution) is read, up to that limit.

    Parameters
    ----------
    path : str or os.PathLike
    what : str
        What the file should be, for the messages ("point-cloud file", "pose.json", ...).
    """
    source = os.fspath(path)
    try:
        status = os.stat(source)
    except FileNotFoundError:
        raise InputError(f"{source}: no such file") from None
    except OSError as err:
        raise InputError(f"{source}: cannot read ({err.strerror or err})") from None
    mode = status.st_mode
    if stat.S_ISDIR(mode):
        raise InputError(f"{source}: is a directory, not a {what}")
    if not (stat.S_ISREG(mode) or stat.S_ISFIFO(mode)):
        raise InputError(f"{source}: is a device or socket, not a {what}")
    if stat.S_ISREG(mode) and (too_costly := unaffordable_read_because(status, what)):
        raise InputError(f"{source}: {too_costly}")
    try:
        with open(source, "rb") as handle:
            # A regular file is read whole (its size was checked above; the read sizes its buffer from
            # it); a size argument would allocate all of MAX_INPUT_BYTES first.
            data = handle.read() if stat.S_ISREG(mode) else handle.read(MAX_INPUT_BYTES + 1)
    except OSError as err:
        raise InputError(f"{source}: cannot read ({err.strerror or err})") from None
    if not data:
        raise InputError(f"{source}: empty file")
    if len(data) > MAX_INPUT_BYTES:
        raise InputError(f"{source}: larger than {MAX_INPUT_BYTES // 1024**3} GiB, not a {what}")
    return data


def withdraw_output(target: str | os.PathLike) -> bool:
    """Remove a regular file an earlier run left at ``target`` (a symlink's target; the link is kept
    dangling), so a command that ends without a result leaves nothing a reader could take for one.
    Streams, devices and ``-`` are left alone. True when a file was removed."""
    name = os.fspath(target)
    if name == STDOUT or _is_stream(name):
        return False
    final = _final_target(name)
    try:
        if not stat.S_ISREG(os.stat(final).st_mode):
            return False
        os.unlink(final)
    except FileNotFoundError:
        return False
    except OSError as err:
        raise InputError(f"{name}: cannot remove the earlier file ({err.strerror or err})") from None
    return True


#: The mark some editors (Windows Notepad, Excel's "CSV UTF-8") put before UTF-8 text: not content.
UTF8_BOM = b"\xef\xbb\xbf"

# Byte-order marks of UTF-16 and UTF-32 text (longest first: UTF-32-LE starts like UTF-16-LE).
_WIDE_BOMS = (
    (b"\xff\xfe\x00\x00", "UTF-32"),
    (b"\x00\x00\xfe\xff", "UTF-32"),
    (b"\xff\xfe", "UTF-16"),
    (b"\xfe\xff", "UTF-16"),
)


def strip_bom(data: bytes, source: str | None = None) -> bytes:
    """``data`` without a leading UTF-8 byte-order mark.

    Every text reader calls this on the file's bytes before parsing, so a BOM never becomes part of
    the first value (which would lose an XYZ file's first row or make a JSON document invalid).
    :func:`read_input` itself keeps the bytes exact: the file's sha256 is taken over them.

    Parameters
    ----------
    data : bytes
        A text file's bytes.
    source : str or None
        The file's name; when given, UTF-16/UTF-32 text (its byte-order mark) is refused by name
        instead of being parsed as bytes.

    Raises
    ------
    InputError
        ``source`` is given and the data starts with a UTF-16 or UTF-32 byte-order mark.
    """
    if data.startswith(UTF8_BOM):
        return data[len(UTF8_BOM) :]
    if source is not None:
        for mark, encoding in _WIDE_BOMS:
            if data.startswith(mark):
                raise InputError(
                    f"{source}: {encoding} text (byte-order mark {mark.hex(' ')}): save it as UTF-8 or ASCII"
                )
    return data


def read_text_input(path: str | os.PathLike, what: str) -> str:
    """An input text file's content: :func:`read_input`, a UTF-8 BOM stripped, decoded as UTF-8.

    Raises
    ------
    InputError
        As :func:`read_input`; also UTF-16/32 text, or bytes that are not UTF-8, naming the file
        and the byte offset.
    """
    source = os.fspath(path)
    data = read_input(path, what)
    text = strip_bom(data, source)
    try:
        return text.decode("utf-8")
    except UnicodeDecodeError as err:
        offset = err.start + len(data) - len(text)
        raise InputError(f"{source}: not UTF-8 text ({err.reason} at byte {offset})") from None


# ---------------------------------------------------------------------------------------------
# Checking, before any work
# ---------------------------------------------------------------------------------------------


def check_output(target: str | os.PathLike, option: str, *, plot: bool = False) -> None:
    """Refuse an output target that could not be written, before any work is spent on it.

    Parameters
    ----------
    target : str or os.PathLike
        The output as the user gave it; ``"-"`` is stdout and always accepted.
    option : str
        The option that named it (``"-o"``, ``"--plot"``), for the message.
    plot : bool
        The target is a figure: its extension must name one of :data:`PLOT_FORMATS`.

    Raises
    ------
    InputError
        One line naming the option and the target, e.g. ``"-o nodir/pose.json: no such folder
        'nodir'"``.
    """
    name = os.fspath(target)
    if plot:
        _check_plot_name(name, option)
    if name == STDOUT:
        return
    problem = _unwritable_because(name)
    if problem:
        raise InputError(f"{option} {name or repr(name)}: {problem}")


def check_output_folder(target: str | os.PathLike, option: str) -> None:
    """Refuse an output folder that could not be created or written into, before any work.

    Parameters
    ----------
    target : str or os.PathLike
        A folder; it may not exist yet (it and its missing parents are created later).
    option : str
        The option that named it, for the message.

    Raises
    ------
    InputError
        One line naming the option and the folder.
    """
    name = os.fspath(target)
    if name == STDOUT or not name:
        raise InputError(f"{option} {name!r}: a folder is needed here")
    existing = os.path.realpath(name)
    while not os.path.exists(existing):  # the first ancestor that exists is where mkdir starts
        existing = os.path.dirname(existing)
    if not os.path.isdir(existing):
        what = "is not a folder" if existing == os.path.realpath(name) else f"{existing!r} is not a folder"
        raise InputError(f"{option} {name}: {what}")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(f"{option} {name}: folder {existing!r} is not writable")


def _check_plot_name(name: str, option: str) -> None:
    try:
        plot_format(name)
    except ValueError as err:
        raise InputError(f"{option} {name}: {err}") from None


def _unwritable_because(name: str) -> str | None:
    """Why ``name`` cannot be written, or None when it can."""
    if not name:
        return "empty file name"
    if _OPEN_STREAM.match(name):
        return None if os.access(name, os.W_OK) else "cannot be written"
    resolved = _final_target(name)
    try:
        status = os.stat(resolved)
    except FileNotFoundError:
        return _folder_unwritable_because(os.path.dirname(resolved))
    except OSError as err:
        return f"cannot be written ({err.strerror or err})"
    if stat.S_ISDIR(status.st_mode):
        return "is a folder, not a file"
    if stat.S_ISFIFO(status.st_mode) or stat.S_ISCHR(status.st_mode):
        return None if os.access(resolved, os.W_OK) else "cannot be written (permission denied)"
    if not stat.S_ISREG(status.st_mode):
        return "is neither a regular file, a FIFO nor a device"
    # Mode bits too: os.access says yes to root for a 0444 file, and a read-only file means "keep".
    if not (status.st_mode & 0o222) or not os.access(resolved, os.W_OK):
        return "is read-only"
    return _folder_unwritable_because(os.path.dirname(resolved))


def _final_target(name: str) -> str:
    # A symlink is followed to the file it names (that is what gets replaced); any other name is
    # kept as given, so messages show the user's own spelling.
    return os.path.realpath(name) if os.path.islink(name) else name


def _folder_unwritable_because(folder: str) -> str | None:
    # The temporary file goes next to the target, so its folder must exist and be writable.
    folder = folder or "."
    if not os.path.exists(folder):
        return f"no such folder {folder!r}"
    if not os.path.isdir(folder):
        return f"{folder!r} is not a folder"
    if not os.access(folder, os.W_OK | os.X_OK):
        return f"folder {folder!r} is not writable"
    return None


# ---------------------------------------------------------------------------------------------
# Writing, after the work
# ---------------------------------------------------------------------------------------------


def write_output(target: str | os.PathLike, data: bytes | str) -> None:
    """Write a finished output whole or not at all, never replacing a stream or a link.

    ``-`` is stdout. A FIFO, a character device or an open stream of this process
    (``/dev/stdout``) is opened and written into. A symlink is followed: its target is written,
    the link stays. A regular file is replaced: the bytes go to a temporary file in the target's
    folder (so the rename never crosses file systems), are flushed and fsync'ed, get the mode of
    the file they replace (a new file: what a plain ``open()`` would give), and ``os.replace``
    moves them into place. On any error the temporary file is removed and the file at ``target``
    is left untouched.

    Parameters
    ----------
    target : str or os.PathLike
        ``"-"``, a regular file (its folder must exist), a symlink, a FIFO or a character device.
        A read-only target is refused.
    data : bytes or str
        The complete content; text is written as UTF-8, newlines untranslated (the same text
        gives the same bytes on every platform).

    Raises
    ------
    InputError
        The target cannot be written; the message names ``target``, not the temporary file.
    """
    data = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    name = os.fspath(target)
    if name == STDOUT:
        _write_stdout(data)
        return
    problem = _unwritable_because(name)
    if problem:
        raise InputError(f"{name}: {problem}")
    try:
        if _is_stream(name):
            _write_into(name, data)
        else:
            _replace_file(Path(_final_target(name)), data)
    except OSError as err:
        raise InputError(f"{name}: cannot write ({err.strerror or err})") from None


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """:func:`write_output` for bytes (a str is a caller's mistake: ``TypeError``)."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"data: expected bytes, got {type(data).__name__}")
    write_output(path, data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """:func:`write_output` for text, UTF-8 (bytes are a caller's mistake: ``TypeError``)."""
    if not isinstance(text, str):
        raise TypeError(f"text: expected str, got {type(text).__name__}")
    write_output(path, text)


def _write_stdout(data: bytes) -> None:
    sys.stdout.flush()  # text printed before must come first
    stream = getattr(sys.stdout, "buffer", None)
    if stream is None:  # a text-only stand-in (e.g. a test's StringIO)
        sys.stdout.write(data.decode("utf-8", errors="replace"))
    else:
        stream.write(data)
        stream.flush()


def _is_stream(name: str) -> bool:
    if _OPEN_STREAM.match(name):
        return True
    try:
        mode = os.stat(name).st_mode
    except FileNotFoundError:
        return False
    return stat.S_ISFIFO(mode) or stat.S_ISCHR(mode)


def _write_into(name: str, data: bytes) -> None:
    # Append: /dev/stdout may be a file the shell opened, with this process's earlier output in it.
    descriptor = os.open(name, os.O_WRONLY | os.O_APPEND)
    with os.fdopen(descriptor, "wb") as handle:
        handle.write(data)


def _replace_file(target: Path, data: bytes) -> None:
    folder = target.parent
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        mode = 0o666 & ~current_umask()
    temp_name = stage_file(folder, target.name, data, mode)
    try:
        os.replace(temp_name, target)
    except BaseException:
        discard_files([temp_name])
        raise
    fsync_folder(folder)


def stage_file(folder, name: str, data: bytes, mode: int) -> str:
    """``data`` written and synced to a temporary file beside ``name`` in ``folder``, with ``mode``; its path.

    The caller renames it into place (a finished file appears whole or not at all) or discards it."""
    descriptor, temp_name = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(descriptor, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temp_name, mode)  # mkstemp creates 0600 files
    except BaseException:
        discard_files([temp_name])
        raise
    return temp_name


def discard_files(names) -> None:
    """Remove each of ``names`` that exists (temporary files left by a failed write)."""
    for name in names:
        try:
            os.unlink(name)
        except FileNotFoundError:
            pass


def current_umask() -> int:
    """The process's umask (read without changing it): the mode a new file gets is ``0o666 & ~umask``."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fsync_folder(folder) -> None:
    """Make the renames into ``folder`` durable (best effort)."""
    # Not every platform lets a folder be opened, hence best-effort.
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass
    finally:
        os.close(descriptor)


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------


def plot_format(target: str | os.PathLike) -> str:
    """The figure format a target names by its extension (``"-"``, stdout, is PNG).

    Raises
    ------
    ValueError
        The extension is none of :data:`PLOT_FORMATS`.
    """
    name = os.fspath(target)
    if name == STDOUT:
        return "png"
    extension = os.path.splitext(name)[1].lower().lstrip(".")
    if extension not in PLOT_FORMATS:
        raise ValueError(
            f"unknown figure format {('.' + extension) if extension else '(no extension)'!r} "
            f"(expected .png, .pdf or .svg)"
        )
    return extension


def render_figure(figure, fmt: str = "png") -> bytes:
    """The bytes of a matplotlib figure in ``fmt`` (png, pdf, svg), same figure → same bytes.

    Parameters
    ----------
    figure : matplotlib.figure.Figure
    fmt : {"png", "pdf", "svg"}
    """
    import matplotlib

    if fmt not in PLOT_FORMATS:
        raise ValueError(f"fmt: expected one of {PLOT_FORMATS}, got {fmt!r}")
    buffer = io.BytesIO()
    # A fixed salt: SVG element ids are otherwise random on every save.
    with matplotlib.rc_context({"svg.hashsalt": "oring"}):
        figure.savefig(buffer, format=fmt, dpi=110, metadata=_FIXED_METADATA[fmt])
    return buffer.getvalue()


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display needed), imported only when a figure is drawn.

    A file name in a title may hold characters the figure's font lacks (a CJK name): matplotlib draws a
    box for each and warns once per glyph on stderr. The name is the user's, not an error, so those
    warnings are silenced; SVG figures keep their text as text, which the browser draws in its own fonts.
    """
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    warnings.filterwarnings("ignore", message=r"Glyph \d+ .* missing from font", category=UserWarning)
    return plt


def save_figure(figure, target=None, fmt: str | None = None) -> bytes:
    """Render ``figure``, close it, write it to ``target`` when given, and return its bytes.

    Parameters
    ----------
    figure : matplotlib.figure.Figure
    target : str, os.PathLike or None
        Where to write (by :func:`write_output`); None renders only.
    fmt : {"png", "pdf", "svg"} or None
        Format; default: the one the target's extension names (PNG without a target).

    Returns
    -------
    bytes
        The rendered figure.
    """
    import matplotlib.pyplot as plt

    if fmt is None:
        fmt = plot_format(target) if target is not None else "png"
    try:
        data = render_figure(figure, fmt)
    finally:
        plt.close(figure)
    if target is not None:
        write_output(target, data)
    return data


def refuse_output_onto_input(target: str, option: str, inputs) -> None:
    """Refuse (InputError) an output ``target`` that is one of a command's ``inputs`` (the same file,
    through any path or link): writing it would replace the very data the command reads."""
    if target == STDOUT or not os.path.exists(target):
        return
    for source in inputs:
        if (
            source is not None
            and source != STDOUT
            and os.path.exists(source)
            and os.path.samefile(target, source)
        ):
            raise InputError(
                f"{option} {target}: is an input of this command ({source}): refusing to overwrite it"
            )


def json_text(document) -> str:
    """The one serialisation of the JSON documents the commands write (pose.json, path.json, record.json,
    a revision's files): indented, keys in their insertion order, NaN and infinity refused, one trailing
    newline. The synthetic samples' truth.json alone sorts its keys
    (:func:`metrology.synthetic.truth.truth_json`)."""
    return json.dumps(document, indent=2, sort_keys=False, allow_nan=False) + "\n"
