#!/usr/bin/env bash
# tests/slurm/cluster.sh: a one-node Slurm cluster on this machine's loopback, for the tests
# in tests/tests/slurm.rs and for CI (.ci/run). Debian 12 (slurm-wlm 22.05), run as root, no
# systemd, no cgroups needed.
#
#   cluster.sh install   apt-get the packages (slurm-wlm without recommends) if sbatch is missing
#   cluster.sh start     write slurm.conf, start munged, slurmctld and slurmd, and return once a
#                        trivial batch job has run (a few seconds); a running cluster is kept
#   cluster.sh stop      cancel the jobs, stop the daemons this script started (by pid file),
#                        remove the state folder and the config
#   cluster.sh status    exit 0 if ready, 1 if something is down, 3 if not started
#
# SLURM_CONF (default /etc/slurm/slurm.conf) is where the config goes; a config this script did
# not write is never touched. CLUSTER_CPUS=N advertises N CPUs (more tasks at once than cores).
set -euo pipefail

CONF=${SLURM_CONF:-/etc/slurm/slurm.conf}
export SLURM_CONF=$CONF
MARK="# written by indoor tests/slurm/cluster.sh"
WAIT=${CLUSTER_WAIT:-60}

say() { echo "cluster.sh: $*" >&2; }
die() { say "error: $*"; exit 1; }

ours() { [ -f "$CONF" ] && [ "$(head -n1 "$CONF")" = "$MARK" ]; }
conf_value() { (sed -n "s/^$1=//p" "$CONF" 2>/dev/null || true) | head -n1; }
state_dir() { local s; s=$(conf_value StateSaveLocation); [ -z "$s" ] || dirname "$s"; }
pid_in() { [ -s "$1" ] && tr -dc '0-9' <"$1" || true; }

# alive PID NAME: the process runs (a zombie does not count: daemons double-fork and init may
# reap them late, so kill -0 would say "alive" for seconds) and is called NAME.
alive() {
  [ -n "${1:-}" ] && [ -r "/proc/$1/status" ] || return 1
  local name state
  name=$(awk '/^Name:/ {print $2}' "/proc/$1/status" 2>/dev/null) || return 1
  state=$(awk '/^State:/ {print $2}' "/proc/$1/status" 2>/dev/null) || return 1
  [ "$name" = "$2" ] && [ "$state" != Z ] && [ "$state" != X ]
}

controller_up() { scontrol ping 2>/dev/null | grep -q 'is UP'; }
node_state() { (sinfo -h -N -n "$1" -o %T 2>/dev/null || true) | head -n1; }
munge_works() { munge -n 2>/dev/null | unmunge >/dev/null 2>&1; }

terminate() {  # terminate PID NAME: SIGTERM, then SIGKILL after 10 s
  local i
  alive "$1" "$2" || return 0
  kill -TERM "$1" 2>/dev/null || true
  for ((i = 0; i < 100; i++)); do alive "$1" "$2" || return 0; sleep 0.1; done
  say "$2 ($1) ignored SIGTERM; killing it"
  kill -KILL "$1" 2>/dev/null || true
}

cmd_install() {
  [ "$(id -u)" = 0 ] || die "install needs root"
  if command -v sbatch >/dev/null && command -v slurmctld >/dev/null && command -v slurmd >/dev/null; then
    return 0
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q
  # Without recommends: munge, the daemons, the client and the basic plugins (9 packages).
  apt-get install -y -q --no-install-recommends slurm-wlm
}

# slurmd and slurmctld bind to the address the host name resolves to (NoInAddrAny), and
# slurmd talks back to srun from 127.0.0.1: the name must resolve to exactly 127.0.0.1.
check_host() {
  local n a
  for n in "$(hostname)" "$(hostname -s)"; do
    a=$( (getent ahostsv4 "$n" 2>/dev/null || true) | awk 'NR == 1 {print $1}')
    [ "$a" = 127.0.0.1 ] || die "host name $n resolves to ${a:-nothing}, not 127.0.0.1; add '127.0.0.1 $n' as the first line of /etc/hosts"
  done
}

start_munge() {
  local dir=$1
  if munge_works; then return 0; fi
  # Without systemd nothing makes munged's runtime folder.
  install -d -o munge -g munge -m 0755 /run/munge
  [ -s /etc/munge/munge.key ] || mungekey --create --keyfile=/etc/munge/munge.key
  chown munge:munge /etc/munge /etc/munge/munge.key
  chmod 0700 /etc/munge
  chmod 0600 /etc/munge/munge.key
  runuser -u munge -- /usr/sbin/munged
  local i
  for ((i = 0; i < 50; i++)); do
    if munge_works; then
      pid_in /run/munge/munged.pid >"$dir/munged.pid"
      return 0
    fi
    sleep 0.1
  done
  die "munged does not answer"
}

write_conf() {
  local dir=$1 host=$2 hw extra=""
  # The node's real hardware, minus its name; CLUSTER_CPUS may claim more CPUs.
  hw=$(slurmd -C | head -n1 | sed 's/^NodeName=[^ ]* //; s/ UpTime=.*//')
  if [ -n "${CLUSTER_CPUS:-}" ]; then
    hw=$(echo "$hw" | sed "s/CPUs=[0-9]*/CPUs=$CLUSTER_CPUS/; s/ Boards=[^ ]*//; s/ SocketsPerBoard=[^ ]*//; s/ CoresPerSocket=[^ ]*//; s/ ThreadsPerCore=[^ ]*//")
    extra="SlurmdParameters=config_overrides"
  fi
  mkdir -p "$(dirname "$CONF")"
  cat >"$CONF" <<EOF
$MARK
ClusterName=indoor-test
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
# A requeued job waits cred_expire + 1 s before it may start again (default 121 s).
AuthInfo=cred_expire=10
# Listen on loopback only, not on every interface.
CommunicationParameters=NoInAddrAny,NoCtldInAddrAny
MpiDefault=none
# No cgroups here: track processes by parentage, no task or accounting plugins.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
# One CPU is one slot, so an array runs as many tasks at once as there are CPUs.
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
# Start array tasks as soon as a CPU frees, and look at held jobs every 2 s (defaults 3 s, 60 s).
SchedulerParameters=batch_sched_delay=0,sched_interval=2
ReturnToService=2
# SIGTERM to SIGKILL on cancel or timeout (default 30 s).
KillWait=5
MailProg=/bin/true
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
$extra
NodeName=$host NodeHostname=$host NodeAddr=127.0.0.1 $hw State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
}

ready() {
  local dir host
  ours || return 3
  dir=$(state_dir)
  host=$(conf_value NodeName | awk '{print $1}')
  alive "$(pid_in "$dir/slurmctld.pid")" slurmctld || return 1
  alive "$(pid_in "$dir/slurmd.pid")" slurmd || return 1
  munge_works || return 1
  controller_up || return 1
  case "$(node_state "$host")" in idle | mixed | allocated | completing) return 0 ;; *) return 1 ;; esac
}

cmd_start() {
  [ "$(id -u)" = 0 ] || die "start needs root"
  command -v slurmctld >/dev/null || die "Slurm is not installed (run: $0 install)"
  if ours; then
    if ready; then say "already running"; return 0; fi
    say "a cluster from an earlier start is half up; stopping it first"
    cmd_stop
  fi
  [ -e "$CONF" ] && die "$CONF was not written by this script; move it away or set SLURM_CONF"
  check_host
  local host dir t0=$SECONDS j state
  host=$(hostname -s)
  dir=$(mktemp -d "${TMPDIR:-/tmp}/indoor-slurm.XXXXXX")
  chmod 0755 "$dir"
  mkdir -p "$dir/state" "$dir/spool" "$dir/log"
  start_munge "$dir"
  write_conf "$dir" "$host"
  slurmctld || die "slurmctld did not start (see $dir/log/slurmctld.log)"
  slurmd || die "slurmd did not start (see $dir/log/slurmd.log)"
  until controller_up && [ "$(node_state "$host")" = idle ]; do
    ((SECONDS - t0 < WAIT)) || die "the node is not idle after ${WAIT} s (see $dir/log)"
    sleep 0.2
  done
  # "Idle" is not yet "jobs start": the scheduler's first pass comes a few seconds after
  # slurmctld starts. A trivial job run to its end proves it has.
  j=$(sbatch --parsable -J cluster-probe -D "$dir" -o /dev/null -e /dev/null --wrap true) || die "sbatch of the probe job failed"
  while [ -n "$(squeue -h -j "$j" 2>/dev/null)" ]; do
    ((SECONDS - t0 < WAIT)) || die "the probe job $j did not finish in ${WAIT} s"
    sleep 0.2
  done
  state=$( (scontrol show job "$j" 2>/dev/null || true) | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | head -n1)
  [ "$state" = COMPLETED ] || die "the probe job $j ended ${state:-without a record} (see $dir/log/slurmd.log)"
  say "ready in $((SECONDS - t0)) s: node $host, state in $dir"
}

cmd_stop() {
  [ "$(id -u)" = 0 ] || die "stop needs root"
  if ! ours; then say "nothing to stop (no config of ours at $CONF)"; return 0; fi
  local dir jobs i
  dir=$(state_dir)
  if controller_up; then
    jobs=$( (squeue -h -o %A 2>/dev/null || true) | sort -u | tr '\n' ' ')
    if [ -n "${jobs// /}" ]; then
      # shellcheck disable=SC2086
      scancel $jobs 2>/dev/null || true
      if alive "$(pid_in "$dir/slurmd.pid")" slurmd; then
        for ((i = 0; i < 150; i++)); do [ -z "$(squeue -h 2>/dev/null)" ] && break; sleep 0.1; done
      fi
    fi
  fi
  terminate "$(pid_in "$dir/slurmd.pid")" slurmd
  terminate "$(pid_in "$dir/slurmctld.pid")" slurmctld
  if [ -s "$dir/munged.pid" ]; then terminate "$(pid_in "$dir/munged.pid")" munged; fi
  rm -f "$CONF"
  case "$dir" in */indoor-slurm.*) rm -rf "$dir" ;; esac
  say "stopped"
}

cmd_status() {
  local rc=0
  ready || rc=$?
  case $rc in 0) echo ready ;; 3) echo "not started" ;; *) echo "degraded (see $(state_dir)/log)" ;; esac
  return $rc
}

case "${1:-}" in
  install) cmd_install ;;
  start) cmd_start ;;
  stop) cmd_stop ;;
  status) cmd_status ;;
  *) echo "usage: $0 install|start|stop|status" >&2; exit 2 ;;
esac
