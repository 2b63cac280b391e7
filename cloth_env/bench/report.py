"""Provenance of measured tables: every Markdown output file starts with its command, date and machine.

The benchmarks (``cloth_env.bench.*``) and the agents' table scripts (``agents.baselines``,
``agents.evaluate``) take ``--md PATH``. They then write what they print to ``PATH`` headed by

* the exact command line (``python -m <module> <arguments>``, prefixed with the environment
  variables that change the result, e.g. ``NUMBA_NUM_THREADS``),
* the UTC date and time of the start and the wall time of the run,
* the machine: CPU model, logical CPUs (``nproc``), memory, and the 1-minute load average at the
  start and at the end (the machine is shared; a high load means slower, noisier timings),
* the software: Python, NumPy, Numba and the git revision of the checkout (``-dirty`` when the
  working tree has uncommitted changes).

The documentation includes these files (``--8<--`` snippets), so a table in the docs is always the
output of its command, never a copy. Usage::

    run = Run("cloth_env.bench.kernel", argv)      # at the start: time, load average
    with run.capture() as out:                     # everything printed is also kept
        ...print the tables...
    run.write(args.md, out.getvalue())             # header + body, if args.md

or ``run = Run(...).tee()`` ... ``run.finish(args.md)`` around code that should not be re-indented.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import io
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

#: Environment variables recorded as a prefix of the command (they change what is measured).
ENV_VARS = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "NUMBA_CACHE_DIR", "CLOTH_NB_SMALL")

_ROOT = Path(__file__).resolve().parents[2]


def command_line(module: str, argv: list[str] | None = None) -> str:
    """``VAR=value python -m module args`` as it would be typed (``argv`` defaults to ``sys.argv[1:]``);
    a ``module`` ending in ``.py`` is a script path: ``python path args``."""
    args = list(sys.argv[1:] if argv is None else argv)
    env = [f"{k}={shlex.quote(os.environ[k])}" for k in ENV_VARS if k in os.environ]
    run = ["python", module] if module.endswith(".py") else ["python", "-m", module]
    return " ".join([*env, *run, *map(shlex.quote, args)])


def cpu_model() -> str:
    """CPU model name from ``/proc/cpuinfo`` (``platform.processor()`` elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(("model name", "hardware", "cpu model")):
                return " ".join(line.split(":", 1)[1].split())
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def _mem_gb() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) / 1024**2
    except (OSError, ValueError, IndexError):
        pass
    return None


def _load() -> float | None:
    try:
        return os.getloadavg()[0]
    except (OSError, AttributeError):
        return None


def _git_revision() -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(_ROOT), "describe", "--always", "--dirty", "--abbrev=7"],
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() or None


def _versions() -> str:
    parts = [f"Python {platform.python_version()}"]
    for name, label in (("numpy", "NumPy"), ("numba", "Numba")):
        mod = sys.modules.get(name)
        if mod is None:
            with contextlib.suppress(ImportError):
                mod = __import__(name)
        if mod is not None:
            parts.append(f"{label} {mod.__version__}")
    rev = _git_revision()
    if rev:
        parts.append(f"git {rev}")
    return ", ".join(parts)


def _duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.0f} s"
    m, s = divmod(round(seconds), 60)
    if m < 60:
        return f"{m} min {s:02d} s"
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min"


def machine(load_start: float | None = None, load_end: float | None = None) -> str:
    """``CPU model, N logical CPUs (nproc), RAM, load average`` as one line."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    parts = [cpu_model(), f"{os.cpu_count()} logical CPUs (nproc {usable})"]
    mem = _mem_gb()
    if mem:
        parts.append(f"{mem:.0f} GB RAM")
    loads = [f"{v:.2f} at {k}" for k, v in (("start", load_start), ("end", load_end)) if v is not None]
    if loads:
        parts.append("1-min load average " + ", ".join(loads))
    return ", ".join(parts)


class _Tee(io.TextIOBase):
    """A stdout that also writes into ``buf``."""

    def __init__(self, buf: io.StringIO, real) -> None:
        self.buf, self.real = buf, real

    def write(self, s):
        self.buf.write(s)
        return self.real.write(s)

    def flush(self):
        self.real.flush()


class Run:
    """One measured run: records the command, UTC start time and load average when created."""

    def __init__(self, module: str, argv: list[str] | None = None, command: str | None = None) -> None:
        self.command = command or command_line(module, argv)
        self.start = _dt.datetime.now(_dt.timezone.utc)
        self.load_start = _load()
        self._t0 = time.perf_counter()

    def header(self, source: str | None = None) -> str:
        """The provenance block (Markdown). ``source``: for tables rendered from stored results,
        the command that measured them; the date and machine are then the rendering's."""
        wall = time.perf_counter() - self._t0
        lines = [f"**Command:** `{self.command}`"]
        if source:  # a table rendered from a stored result: the measurement's date is not this one
            lines.append(f"**Rendered from the stored output of:** {source} (that run's date and machine are "
                         "given with the table)")
        when = "Rendered" if source else "Run"
        lines.append(f"**{when}:** {self.start:%Y-%m-%d %H:%M} UTC, {_duration(wall)} wall time. "
                     f"**Machine:** {machine(self.load_start, _load())}. **Software:** {_versions()}.")
        return "  \n".join(lines)

    def write(self, path: str | os.PathLike | None, body: str, source: str | None = None) -> Path | None:
        """Write header + ``body`` to ``path`` (nothing when ``path`` is None); returns the path."""
        if not path:
            return None
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f"{self.header(source)}\n\n{body.strip()}\n")
        print(f"wrote {path}", file=sys.stderr)
        return path

    def tee(self) -> "Run":
        """Start keeping a copy of stdout (printing goes on as usual); :meth:`finish` ends it."""
        self._buf = io.StringIO()
        self._real = sys.stdout
        sys.stdout = _Tee(self._buf, self._real)
        return self

    def finish(self, path: str | os.PathLike | None, source: str | None = None,
               code: bool = False) -> Path | None:
        """Stop the :meth:`tee` and write what was printed since to ``path`` (if given);
        ``code=True`` puts it in a fenced text block (plain-text output)."""
        sys.stdout.flush()
        sys.stdout = self._real
        body = self._buf.getvalue()
        return self.write(path, f"```text\n{body.rstrip()}\n```" if code else body, source)

    @contextlib.contextmanager
    def capture(self):
        """Print as usual and also keep a copy of stdout (yields the ``io.StringIO`` copy)."""
        buf = io.StringIO()
        real = sys.stdout
        sys.stdout = _Tee(buf, real)
        try:
            yield buf
        finally:
            sys.stdout = real


def add_md_argument(parser) -> None:
    """``--md PATH`` with the shared help text."""
    parser.add_argument("--md", metavar="PATH", default=None,
                        help="also write the output as Markdown to PATH, headed by the command line, "
                             "UTC date, wall time, machine and software versions (cloth_env.bench.report)")


def main(argv: list[str] | None = None) -> int:
    """``python -m cloth_env.bench.report --md PATH [--code] -- COMMAND ...``: run COMMAND, print its
    output, and write it to PATH headed by COMMAND, date and machine (for scripts without ``--md``)."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m cloth_env.bench.report", description=main.__doc__)
    p.add_argument("--md", required=True, metavar="PATH")
    p.add_argument("--code", action="store_true", help="put the output in a fenced text block")
    p.add_argument("command", nargs=argparse.REMAINDER, help="-- then the command to run")
    a = p.parse_args(argv)
    cmd = a.command[1:] if a.command[:1] == ["--"] else a.command
    if not cmd:
        p.error("give the command after --")
    env = [f"{k}={shlex.quote(os.environ[k])}" for k in ENV_VARS if k in os.environ]
    run = Run("", command=" ".join([*env, *map(shlex.quote, cmd)]))
    out = subprocess.run(cmd, stdout=subprocess.PIPE, text=True)
    sys.stdout.write(out.stdout)
    if out.returncode == 0:
        run.write(a.md, f"```text\n{out.stdout.rstrip()}\n```" if a.code else out.stdout)
    return out.returncode


if __name__ == "__main__":
    sys.exit(main())
