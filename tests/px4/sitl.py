"""Start a real PX4 SITL (SIH quadrotor) in a private network namespace, and run processes beside it.

For the PX4 tests (tests/px4) and for benchmarks that fly PX4 (``benchmarks/compare.py
--autopilot px4``)::

    from tests.px4.sitl import px4_sitl

    with px4_sitl(speed=4, log_dir=out) as px4:          # ns + PX4, waited to "Ready for takeoff"
        px4.observer(out / "gcs.jsonl", "--truth-hz", "50")   # modes, arming, SIH ground truth
        proc = px4.ns.run([sys.executable, "-m", "companion", "run", "--target",
                           px4.onboard_url, "--log", str(out), "--json", ...], timeout_s=300)
        px4.restart_px4()                                 # a crash and a new PX4, same instance

* Where PX4 is: ``$COMPANION_PX4_SITL`` (a folder holding ``run-px4``), else
  ``<repo root>/../shared/px4-sitl``.  :func:`unavailable_reason` says in one line why PX4
  cannot run here (no folder, no unshare/nsenter/ip/mount, or namespaces not permitted), for a
  test to skip on.
* One namespace per :class:`NetNamespace`: a holder process made by ``unshare -n -m`` brings
  ``lo`` up, mounts a private /tmp and waits; every process of the run enters it with
  ``nsenter --net --mount``, so PX4, the companion and any observer talk over the namespace's
  own 127.0.0.1 and never meet another run's ports.  The private /tmp matters as much: PX4 SITL
  keeps ``/tmp/px4_lock-N`` and ``/tmp/px4-sock-N`` by instance number and sets its system id to
  N + 1, so with it every run is instance 0 (system id 1, ports 14540/14580, as a user's PX4),
  however many run side by side.  Folders of the real /tmp a run needs (its log folder) are
  bound back into the private one at the same path.
* Cleanup: every process started here gets its own process group and ``PR_SET_PDEATHSIG``
  (SIGKILL when the test process dies), and :meth:`NetNamespace.close` kills each group it
  started, by id, then the holder: the namespace goes with its last process.

Nothing here reads the companion's code: it starts programs and reads their output files.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

ROOT = Path(__file__).resolve().parents[2]  # the repository root
ENV_VAR = "COMPANION_PX4_SITL"
READY_LINE = "Ready for takeoff"
ONBOARD_REMOTE_BASE = 14540  # PX4 sends onboard/API traffic to 14540 + N ...
ONBOARD_LOCAL_BASE = 14580  # ... and listens on 14580 + N
GCS_REMOTE_PORT = 14550  # PX4 sends GCS traffic here (every instance)
GCS_LOCAL_BASE = 18570  # ... and listens on 18570 + N
PR_SET_PDEATHSIG = 1


def px4_dir() -> Path:
    """The folder that should hold ``run-px4`` (env var, else ``../shared/px4-sitl``)."""
    env = os.environ.get(ENV_VAR)
    return Path(env).expanduser() if env else ROOT.parent / "shared" / "px4-sitl"


def unavailable_reason() -> str | None:
    """None if PX4 SITL can run here in a private namespace, else why not (one line)."""
    run = px4_dir() / "run-px4"
    if not (run.is_file() and os.access(run, os.X_OK)):
        where = f"${ENV_VAR}" if os.environ.get(ENV_VAR) else "the default ../shared/px4-sitl"
        return f"PX4 SITL not found: no executable {run} ({where}; set {ENV_VAR})"
    for tool in ("unshare", "nsenter", "ip", "mount"):
        if shutil.which(tool) is None:
            return f"PX4 SITL tests need '{tool}' (util-linux / iproute2), not found"
    try:  # the real thing: a namespace as the runs make it (mounts, private /tmp, lo up)
        NetNamespace().open().close()
    except (OSError, RuntimeError) as exc:
        why = (str(exc).strip().splitlines() or ["no reason given"])[-1]
        return f"cannot make a private network + mount namespace (unshare -n -m): {why}"
    return None


_LIBC = ctypes.CDLL(None, use_errno=True)  # loaded here: a forked child must not dlopen


def _die_with_parent() -> None:
    """preexec_fn: own process group, SIGKILL when the parent dies (no orphaned PX4)."""
    os.setpgid(0, 0)
    _LIBC.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)


def child_env(**extra: str) -> dict[str, str]:
    """Environment for a Python child: the repository importable, pymavlink in MAVLink 2."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["MAVLINK20"] = "1"
    env.update(extra)
    return env


# The holder of a namespace: private mounts, a private /tmp (PX4's /tmp/px4_lock-N and
# /tmp/px4-sock-N are then this namespace's alone, so every run can be instance 0 = system id 1)
# with the given folders of the real /tmp bound back in, lo up; then it waits.
_HOLDER = r"""set -e
mount --make-rprivate /
stage=$(mktemp -d /dev/shm/px4ns.XXXXXX)
mount --bind /tmp "$stage"
mount -t tmpfs -o mode=1777 px4ns /tmp
for d in "$@"; do
  case "$d" in /tmp/*) mkdir -p "$d"; mount --bind "$stage${d#/tmp}" "$d" ;; esac
done
umount "$stage"
rmdir "$stage"
ip link set lo up
echo up
exec sleep 100000
"""


class NetNamespace:
    """A private network + mount namespace (``lo`` up, own /tmp) and the processes started in it.

    ``keep`` are folders of the real /tmp that processes inside must see (log folders, a test's
    tmp_path); they are bound into the private /tmp at the same paths.  Paths outside /tmp are
    shared as usual.
    """

    def __init__(self, keep: Sequence[Path] = ()) -> None:
        kept = (Path(k).resolve() for k in keep)
        under_tmp = {k for k in kept if k.is_relative_to("/tmp")}
        self.keep = tuple(sorted(under_tmp, key=lambda k: len(k.parts)))  # parents first
        self._holder: subprocess.Popen[str] | None = None
        self._procs: list[subprocess.Popen[Any]] = []

    def __enter__(self) -> NetNamespace:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> NetNamespace:
        """Start the holder; return once its mounts are made and ``lo`` is up."""
        for k in self.keep:
            if not k.exists():
                k.mkdir(parents=True)
        self._holder = subprocess.Popen(
            ["unshare", "-n", "-m", "sh", "-c", _HOLDER, "sh", *map(str, self.keep)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
            preexec_fn=_die_with_parent)
        assert self._holder.stdout is not None
        line = self._holder.stdout.readline()  # "up", or EOF if the script failed
        if line.strip() != "up":
            self._holder.wait(timeout=30)
            err = self._holder.stderr.read() if self._holder.stderr else ""
            self.close()
            raise RuntimeError(f"network namespace not made: {err.strip() or 'holder died'}")
        return self

    @property
    def holder_pid(self) -> int:
        if self._holder is None or self._holder.poll() is not None:
            raise RuntimeError("the namespace is not open")
        return self._holder.pid

    def popen(self, argv: Sequence[str], **kwargs: Any) -> subprocess.Popen[Any]:
        """Start ``argv`` inside the namespace (its own process group); keeps it for close()."""
        kwargs.setdefault("stdin", subprocess.DEVNULL)
        kwargs.setdefault("env", child_env())
        cwd = str(kwargs.pop("cwd", ROOT))
        pid = self.holder_pid
        proc = subprocess.Popen(["nsenter", f"--net=/proc/{pid}/ns/net",
                                 f"--mount=/proc/{pid}/ns/mnt", f"--wd={cwd}", "--", *argv],
                                preexec_fn=_die_with_parent, **kwargs)
        self._procs.append(proc)
        return proc

    def run(self, argv: Sequence[str], timeout_s: float, **kwargs: Any
            ) -> subprocess.CompletedProcess[str]:
        """Run ``argv`` inside the namespace to its end (killed after ``timeout_s``), text output."""
        kwargs.setdefault("stdout", subprocess.PIPE)
        kwargs.setdefault("stderr", subprocess.PIPE)
        proc = self.popen(argv, text=True, **kwargs)
        try:
            out, err = proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            kill_group(proc)
            out, err = proc.communicate()
        return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)

    def close(self) -> None:
        """Kill every process started here (each by its group id), then the holder."""
        for proc in reversed(self._procs):
            kill_group(proc)
        self._procs.clear()
        if self._holder is not None:
            kill_group(self._holder)
            for stream in (self._holder.stdout, self._holder.stderr):
                if stream is not None:
                    stream.close()
            self._holder = None


def kill_group(proc: subprocess.Popen[Any], sig: int = signal.SIGKILL, wait_s: float = 10.0) -> None:
    """Send ``sig`` to the process group of ``proc`` (it leads one) and reap it."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, sig)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=wait_s)


@dataclass
class Px4Process:
    """One PX4 SITL (``run-px4``) running in a namespace; its output goes to ``log_path``."""

    ns: NetNamespace
    instance: int
    speed: float
    workdir: Path
    log_path: Path
    proc: subprocess.Popen[bytes] | None = None
    _log: IO[bytes] | None = field(default=None, repr=False)

    def start(self, ready_timeout_s: float = 120.0) -> Px4Process:
        """Start PX4 and wait for "Ready for takeoff" in its output (RuntimeError if it died)."""
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "ab")  # noqa: SIM115 - closed in stop()
        start_at = self._log.tell()
        argv = [str(px4_dir() / "run-px4"), "--instance", str(self.instance), "--speed",
                f"{self.speed:g}", "--workdir", str(self.workdir)]
        self.proc = self.ns.popen(argv, stdout=self._log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + ready_timeout_s
        while time.monotonic() < deadline:
            if READY_LINE in self.output(start_at):
                return self
            if self.proc.poll() is not None:
                break
            time.sleep(0.1)
        tail = self.output(start_at)[-1500:]
        self.stop()
        raise RuntimeError(f"PX4 not ready (rc={self.proc.returncode}):\n{tail}")

    def output(self, start: int = 0) -> str:
        try:
            with open(self.log_path, "rb") as f:
                f.seek(start)
                return f.read().decode("utf-8", "replace")
        except OSError:
            return ""

    def kill(self, sig: int = signal.SIGKILL) -> None:
        """Signal PX4 (SIGKILL: a crash) and wait for it to end."""
        if self.proc is not None:
            kill_group(self.proc, sig)

    def stop(self) -> None:
        """SIGTERM, then SIGKILL after 5 s; close the log."""
        if self.proc is not None and self.proc.poll() is None:
            kill_group(self.proc, signal.SIGTERM, wait_s=5.0)
            kill_group(self.proc)
        if self._log is not None:
            self._log.close()
            self._log = None

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    # ports inside the namespace (PX4 SITL's usual ones for instance N)
    @property
    def onboard_remote_port(self) -> int:
        return ONBOARD_REMOTE_BASE + self.instance

    @property
    def onboard_local_port(self) -> int:
        return ONBOARD_LOCAL_BASE + self.instance

    @property
    def gcs_local_port(self) -> int:
        return GCS_LOCAL_BASE + self.instance

    @property
    def onboard_url(self) -> str:
        """Where a companion listens for PX4's onboard link: ``udp:127.0.0.1:14540+N``."""
        return f"udp:127.0.0.1:{self.onboard_remote_port}"


@dataclass
class Px4Run:
    """What :func:`px4_sitl` yields: the namespace, the PX4 in it, and its files."""

    ns: NetNamespace
    px4: Px4Process
    log_dir: Path

    @property
    def onboard_url(self) -> str:
        return self.px4.onboard_url

    def restart_px4(self, sig: int = signal.SIGKILL, ready_timeout_s: float = 120.0) -> Px4Process:
        """Kill PX4 (a crash by default) and start a new one: same namespace, instance, workdir."""
        old = self.px4
        old.kill(sig)
        old.stop()
        self.px4 = Px4Process(self.ns, old.instance, old.speed, old.workdir, old.log_path)
        return self.px4.start(ready_timeout_s)

    def observer(self, out: Path, *args: str) -> subprocess.Popen[bytes]:
        """Start tests/px4/observer.py on the GCS link (JSON lines to ``out``) in the namespace."""
        argv = [sys.executable, "-m", "tests.px4.observer", "--out", str(out),
                "--px4-port", str(self.px4.gcs_local_port), *args]
        return self.ns.popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


@contextlib.contextmanager
def px4_sitl(speed: float = 4.0, log_dir: Path | None = None, instance: int = 0,
             ready_timeout_s: float = 120.0, keep: Sequence[Path] = ()) -> Iterator[Px4Run]:
    """A namespace with one PX4 SITL ready for take-off; everything killed on exit.

    ``log_dir`` receives ``px4.log`` and PX4's work dir (``px4-wd``); a temporary folder
    (removed afterwards) when None.  It and ``keep`` are visible inside the namespace.
    """
    reason = unavailable_reason()
    if reason is not None:
        raise RuntimeError(reason)
    tmp = None
    if log_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="px4-run-")
        log_dir = Path(tmp.name)
    log_dir = log_dir.resolve()
    log_dir.mkdir(parents=True, exist_ok=True)
    # what the processes inside need from the real /tmp (only paths under /tmp are bound back)
    ns = NetNamespace((log_dir, ROOT, px4_dir(), Path(sys.prefix), *keep)).open()
    run: Px4Run | None = None
    try:
        px4 = Px4Process(ns, instance, speed, log_dir / "px4-wd", log_dir / "px4.log")
        run = Px4Run(ns, px4, log_dir)
        px4.start(ready_timeout_s)
        yield run
    finally:
        if run is not None:
            run.px4.stop()
        ns.close()
        if tmp is not None:
            tmp.cleanup()
