"""A real single-node Slurm cluster on this machine, for the tests.

:func:`start_cluster` writes a private munge key and ``slurm.conf`` into a
temporary folder, starts ``munged``, ``slurmctld`` and
``slurmd`` there (as root, on free loopback ports, the node described by
``slurmd -C``), points ``SLURM_CONF`` at it and waits for the node to be idle.
:meth:`Cluster.stop` cancels every job, waits for the queue to empty and stops
the daemons.  Nothing is written outside the folder, so a machine's own Slurm (if
any) is untouched.

Plugins that need systemd or cgroups are avoided: ``proctrack/linuxproc``,
``task/none``, no accounting (the executor falls back from ``sacct`` to
``squeue`` for job states).  No ``cgroup.conf`` is written: slurmd reads one
when it sits beside ``slurm.conf`` and then insists on a cgroup plugin (Slurm
22.05 has no ``CgroupPlugin=disabled``).  ``cred_expire=10`` shortens the wait of
a requeued job before it may start again (120 s by default).
"""

from __future__ import annotations

import ctypes
import os
import shutil
import signal
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

#: Debian packages that hold the daemons and client commands.
PACKAGES = "slurm-wlm munge"
DAEMONS = ("munged", "slurmctld", "slurmd")
CLIENTS = ("sbatch", "squeue", "scancel", "scontrol", "sinfo", "srun")
#: Seconds the node gets to register and become idle (measured: 2-3 s on an idle machine).
START_TIMEOUT_S = 60.0

SLURM_CONF = """\
ClusterName=sphgridtest
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={ctld_port}
SlurmdPort={slurmd_port}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={munge_socket},cred_expire=10
StateSaveLocation={root}/state
SlurmdSpoolDir={root}/spool
SlurmctldPidFile={root}/slurmctld.pid
SlurmdPidFile={root}/slurmd.pid
SlurmctldLogFile={root}/log/slurmctld.log
SlurmdLogFile={root}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SwitchType=switch/none
MpiDefault=none
MailProg=/bin/true
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=30
KillWait=30
MinJobAge=600
{node} NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=test Nodes={host} Default=YES MaxTime=60 State=UP
"""


class ClusterUnavailable(RuntimeError):
    """This machine cannot run the test cluster (the reason says why)."""


@dataclass
class Cluster:
    root: Path
    conf: Path
    partition: str = "test"
    procs: dict = field(default_factory=dict)

    def env(self) -> dict:
        return {**os.environ, "SLURM_CONF": str(self.conf)}

    def run(self, *cmd, check=True) -> str:
        p = subprocess.run(list(cmd), capture_output=True, text=True, env=self.env(),
                           timeout=60)
        if check and p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: {p.stderr.strip()}")
        return p.stdout

    def logs(self) -> str:
        out = []
        for f in sorted((self.root / "log").glob("*")):
            out.append(f"--- {f.name}\n" + "\n".join(f.read_text().splitlines()[-15:]))
        return "\n".join(out)

    def stop(self) -> None:
        """Cancel every job, wait for the queue to empty, stop the daemons."""
        if self.procs.get("slurmctld") is not None:
            try:
                self.run("scancel", "--full", "--partition", self.partition, check=False)
                deadline = time.time() + 60
                while time.time() < deadline and self.run(
                        "squeue", "-h", "-t", "PD,R,CG,S", check=False).strip():
                    time.sleep(0.5)
            except (subprocess.TimeoutExpired, OSError):
                pass
        for name in ("slurmd", "slurmctld", "munged"):
            p = self.procs.pop(name, None)
            if p is None or p.poll() is not None:
                continue
            p.terminate()
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _die_with_us() -> None:
    """In a daemon's child: SIGTERM when the test process dies, whatever kills it."""
    ctypes.CDLL(None).prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG


def _node_line() -> str:
    """This node as ``slurmd -C`` describes it (CPUs, sockets, cores, memory)."""
    out = subprocess.run(["slurmd", "-C"], capture_output=True, text=True, timeout=60)
    line = next((x for x in out.stdout.splitlines() if x.startswith("NodeName=")), None)
    if line is None:
        raise ClusterUnavailable(f"slurmd -C did not describe this node: {out.stderr.strip()}")
    return line


def check_machine() -> None:
    """Raise :class:`ClusterUnavailable` where the cluster truly cannot start."""
    if os.geteuid() != 0:
        raise ClusterUnavailable("the test cluster's daemons run as root (SlurmUser=root); "
                                 "run the tests as root, as CI does")
    missing = [t for t in (*DAEMONS, *CLIENTS) if shutil.which(t) is None]
    if missing:
        raise ClusterUnavailable(f"{', '.join(missing)} not installed (Debian packages "
                                 f"{PACKAGES}: apt-get install {PACKAGES}, or tools/setup.sh "
                                 "as root)")


def start_cluster(root: Path) -> Cluster:
    """Configure and start the cluster in ``root``; the node is idle on return."""
    check_machine()
    root = Path(root)
    for sub in ("munge", "state", "spool", "log"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    os.chmod(root, 0o755)  # munged wants its socket's folders searchable
    key = root / "munge" / "munge.key"
    key.write_bytes(os.urandom(1024))
    key.chmod(0o600)
    socket_path = root / "munge" / "munge.socket"
    host = socket.gethostname().split(".")[0]
    node = _node_line().split()
    node[0] = f"NodeName={host}"
    conf = root / "slurm.conf"
    conf.write_text(SLURM_CONF.format(host=host, ctld_port=_free_port(),
                                      slurmd_port=_free_port(), munge_socket=socket_path,
                                      root=root, node=" ".join(node)))
    cluster = Cluster(root=root, conf=conf)
    env = cluster.env()

    def daemon(name, *args):
        log = open(root / "log" / f"{name}.out", "w")
        cluster.procs[name] = subprocess.Popen([name, *args], stdout=log, stderr=log, env=env,
                                               preexec_fn=_die_with_us,
                                               start_new_session=True)

    try:
        daemon("munged", "--foreground", "--force", f"--socket={socket_path}",
               f"--key-file={key}", f"--log-file={root / 'log' / 'munged.log'}",
               f"--pid-file={root / 'munge' / 'munged.pid'}",
               f"--seed-file={root / 'munge' / 'munged.seed'}")
        _wait(lambda: socket_path.exists(), cluster, "munged did not create its socket")
        daemon("slurmctld", "-D", "-f", str(conf))
        daemon("slurmd", "-D", "-f", str(conf))
        _wait(lambda: cluster.run("sinfo", "-h", "-N", "-o", "%t", check=False).strip()
              == "idle", cluster, "the node did not become idle")
    except BaseException:
        cluster.stop()
        raise
    return cluster


def _wait(ok, cluster: Cluster, what: str) -> None:
    deadline = time.time() + START_TIMEOUT_S
    while time.time() < deadline:
        dead = [n for n, p in cluster.procs.items() if p.poll() is not None]
        if dead:
            raise RuntimeError(f"{', '.join(dead)} exited while starting:\n{cluster.logs()}")
        if ok():
            return
        time.sleep(0.3)
    raise RuntimeError(f"{what} within {START_TIMEOUT_S:.0f} s:\n{cluster.logs()}")
