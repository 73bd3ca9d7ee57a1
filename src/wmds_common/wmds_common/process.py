"""Starting graph nodes as separate processes, the way ``ros2 run`` does.

Used by ``wmds run`` and by every test that starts real nodes. Resolution order
for an executable: ``ros2 run`` semantics first (the package's prefix from the
ament index, then ``<prefix>/lib/<package>/<executable>``), then the console
script installed next to this Python (an editable install in ``.venv``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import IO

__all__ = ['resolve_executable', 'ros_args', 'NodeProcess']

#: Module-level name: inside NodeProcess, ``signal`` is the method.
_SIGINT = signal.SIGINT


def resolve_executable(package: str, executable: str) -> list[str]:
    """Return the command that starts ``executable`` of ``package``.

    Raises
    ------
    FileNotFoundError
        Naming the package, the executable and where it was looked for.
    """
    looked: list[str] = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if not prefix:
            continue
        marker = Path(prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
        candidate = Path(prefix) / 'lib' / package / executable
        looked.append(str(candidate))
        if marker.is_file() and candidate.is_file() and os.access(candidate, os.X_OK):
            return [str(candidate)]
    script = Path(sys.prefix) / 'bin' / executable
    looked.append(str(script))
    if script.is_file():
        return [str(script)]
    raise FileNotFoundError(f'executable {executable!r} of package {package!r} not found '
                            f'(looked in {", ".join(looked)})')


def _format_value(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, list | tuple):
        return '[' + ','.join(_format_value(v) for v in value) + ']'
    if isinstance(value, str):
        return value
    return repr(value)


def ros_args(params_files: Sequence[str | os.PathLike[str]] = (),
             overrides: Mapping[str, object] | None = None,
             node: str | None = None) -> list[str]:
    """Build ``--ros-args --params-file F -p [node:]name:=value ...`` for a command line.

    rcl gives a plain ``-p name:=value`` the rank of the file's ``/**`` section:
    a value in the node's own section of a parameter file wins over it. With
    ``node`` the overrides are written ``-p node:name:=value`` and win.
    """
    args = ['--ros-args']
    for path in params_files:
        args += ['--params-file', os.fspath(path)]
    prefix = f'{node}:' if node else ''
    for name, value in (overrides or {}).items():
        args += ['-p', f'{prefix}{name}:={_format_value(value)}']
    return args


class NodeProcess:
    """One node in its own process; its output is read by a named thread.

    Parameters
    ----------
    package, executable : str
        As for ``ros2 run``.
    params_files : sequence of path
        Parameter files (the profile), in order.
    overrides : mapping
        ``-p <executable>:name:=value`` overrides (they win over the files; the
        node name is the executable name, interfaces.md).
    env : mapping or None
        Environment of the process (default: this one).
    on_line : callable or None
        Called with each output line (stdout and stderr merged), without the
        newline; default: print it prefixed with ``[executable]``.
    """

    def __init__(self, package: str, executable: str,
                 params_files: Sequence[str | os.PathLike[str]] = (),
                 overrides: Mapping[str, object] | None = None,
                 env: Mapping[str, str] | None = None,
                 on_line: Callable[[str], None] | None = None,
                 extra_args: Sequence[str] = ()) -> None:
        self.package = package
        self.executable = executable
        self.command = (resolve_executable(package, executable)
                        + ros_args(params_files, overrides, node=executable)
                        + list(extra_args))
        self.env = dict(env if env is not None else os.environ)
        self.env.setdefault('PYTHONUNBUFFERED', '1')
        self.lines: list[str] = []
        self._lock = threading.Lock()
        self._on_line = on_line
        self.proc: subprocess.Popen[str] | None = None
        self._reader: threading.Thread | None = None

    def start(self) -> NodeProcess:
        """Start the process (idempotent)."""
        if self.proc is None:
            self.proc = subprocess.Popen(
                self.command, env=self.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, text=True, bufsize=1, start_new_session=True)
            assert self.proc.stdout is not None
            self._reader = threading.Thread(target=self._read, args=(self.proc.stdout,),
                                            name=f'output-{self.executable}', daemon=True)
            self._reader.start()
        return self

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            line = line.rstrip('\n')
            with self._lock:
                self.lines.append(line)
            if self._on_line is not None:
                self._on_line(line)
            else:
                print(f'[{self.executable}] {line}', flush=True)

    @property
    def pid(self) -> int:
        """Process id (the process must have been started)."""
        assert self.proc is not None
        return self.proc.pid

    @property
    def returncode(self) -> int | None:
        """Exit code, or None while it runs."""
        return None if self.proc is None else self.proc.poll()

    def alive(self) -> bool:
        """True while the process runs."""
        return self.proc is not None and self.proc.poll() is None

    def output(self) -> str:
        """All output so far."""
        with self._lock:
            return '\n'.join(self.lines)

    def wait_for_output(self, text: str, timeout: float) -> bool:
        """Wait until a line containing ``text`` appeared; False on timeout or exit."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if any(text in line for line in self.lines):
                    return True
            if not self.alive():
                time.sleep(0.1)
                with self._lock:
                    return any(text in line for line in self.lines)
            time.sleep(0.02)
        return False

    def signal(self, sig: int) -> None:
        """Send SIGSTOP, SIGCONT, SIGKILL or any other signal to the process."""
        if self.alive():
            os.kill(self.pid, sig)

    def stop(self, timeout: float = 10.0, sig: int = _SIGINT) -> int | None:
        """Ask the process to stop with SIGINT, kill it after ``timeout``; return its code.

        The kill goes to the process's group. Bounded: ``timeout`` + 5 s at most; a
        process that outlives SIGKILL gives None.
        """
        if self.proc is None:
            return 0
        if self.proc.poll() is None:
            try:
                os.kill(self.proc.pid, signal.SIGCONT)
                os.kill(self.proc.pid, sig)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                try:   # its group (its own session): what it started goes too
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                try:
                    self.proc.wait(5.0)
                except subprocess.TimeoutExpired:
                    pass   # stuck in the kernel: the test's process guard names it
        if self._reader is not None:
            self._reader.join(2.0)
        return self.proc.returncode

    def __enter__(self) -> NodeProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
