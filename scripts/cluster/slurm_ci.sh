#!/bin/bash
# A real one-node Slurm cluster on this machine (slurmctld and slurmd on loopback, 2 CPUs), and the sharded sweep
# run on it as a user would: `sbatch --array` of scripts/cluster/slurm-sweep.sh, one task requeued midway
# (`scontrol requeue`, so it resumes from its journal), the merge job with `--dependency=afterok`, and the merged
# results.csv compared byte for byte with an unsharded run of the same sweep. Run by .ci/run as root:
#
#   bash scripts/cluster/slurm_ci.sh target/release/armctl target/ci-slurm
#
# Installs slurm-wlm and munge from Debian when they are missing.
set -euo pipefail
ARMCTL=$(realpath "${1:?usage: slurm_ci.sh ARMCTL OUT}")
OUT=$(realpath -m "${2:?usage: slurm_ci.sh ARMCTL OUT}")
REPO=$(cd "$(dirname "$0")/../.." && pwd)
SWEEP=${SWEEP:-$REPO/scenarios/sweeps/thesis-montecarlo-100k.toml}
SHARDS=${SHARDS:-4}
LIMIT=${LIMIT:-20000}

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurm-wlm munge
fi
rm -rf "$OUT"
mkdir -p "$OUT"/{etc,spool/ctld,spool/d,log,run}
HOST=$(hostname -s)

# munge: a key of this run's own, the daemon as the munge user.
MUNGE_DIR="$OUT/munge"
mkdir -p "$MUNGE_DIR"/{etc,run,log,lib}
dd if=/dev/urandom bs=1 count=1024 of="$MUNGE_DIR/etc/munge.key" status=none
chown -R munge:munge "$MUNGE_DIR"
chmod 700 "$MUNGE_DIR/etc" && chmod 400 "$MUNGE_DIR/etc/munge.key"
runuser -u munge -- /usr/sbin/munged --key-file="$MUNGE_DIR/etc/munge.key" \
  --socket="$MUNGE_DIR/run/munge.socket.2" --pid-file="$MUNGE_DIR/run/munged.pid" \
  --log-file="$MUNGE_DIR/log/munged.log" --seed-file="$MUNGE_DIR/lib/munged.seed" --force

cat > "$OUT/etc/slurm.conf" <<CONF
ClusterName=armctl-ci
SlurmctldHost=$HOST(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$MUNGE_DIR/run/munge.socket.2
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
ReturnToService=2
JobRequeue=1
StateSaveLocation=$OUT/spool/ctld
SlurmdSpoolDir=$OUT/spool/d
SlurmctldPidFile=$OUT/run/slurmctld.pid
SlurmdPidFile=$OUT/run/slurmd.pid
SlurmctldLogFile=$OUT/log/slurmctld.log
SlurmdLogFile=$OUT/log/slurmd.log
SlurmctldPort=16817
SlurmdPort=16818
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=ci Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$OUT/etc/slurm.conf"
cleanup() {
  scancel --quiet --user=root 2>/dev/null || true
  [ -f "$OUT/run/slurmd.pid" ] && kill "$(cat "$OUT/run/slurmd.pid")" 2>/dev/null || true
  [ -f "$OUT/run/slurmctld.pid" ] && kill "$(cat "$OUT/run/slurmctld.pid")" 2>/dev/null || true
  [ -f "$MUNGE_DIR/run/munged.pid" ] && kill "$(cat "$MUNGE_DIR/run/munged.pid")" 2>/dev/null || true
}
trap cleanup EXIT
slurmctld -i
slurmd
for _ in $(seq 60); do
  if sinfo -h -o '%T' 2>/dev/null | grep -qE '^idle'; then break; fi
  sleep 1
done
sinfo
sinfo -h -o '%T' | grep -qE '^idle' || { echo "the node did not come up"; tail -20 "$OUT"/log/*.log; exit 1; }

# The sweep, cut to LIMIT runs so that each task lasts seconds, written as its own file.
WORK="$OUT/work"
mkdir -p "$WORK"
SWEEP_DIR=$(cd "$(dirname "$SWEEP")" && pwd)
sed -E -e "s/^(runs|samples) *= *[0-9_]+/\1 = $LIMIT/" -e "s|^scenario *= *\"([^/][^\"]*)\"|scenario = \"$SWEEP_DIR/\1\"|" \
  "$SWEEP" > "$WORK/sweep.toml"
grep -qE "^(runs|samples) = $LIMIT" "$WORK/sweep.toml" || { echo "cannot set the run count of $SWEEP"; exit 1; }
cd "$WORK"
JOB=$(ARMCTL="$ARMCTL" SWEEP="$WORK/sweep.toml" OUT="$WORK/cluster" \
  sbatch --parsable --array=1-"$SHARDS" --cpus-per-task=1 --output="$WORK/task-%A_%a.log" --open-mode=append \
  "$REPO/scripts/cluster/slurm-sweep.sh")
echo "submitted array job $JOB ($SHARDS tasks)"
# Requeue task 1 once it has journaled some runs: it restarts and must resume, not start over.
for _ in $(seq 600); do
  if ls "$WORK/cluster/shard-1/chunks/"* >/dev/null 2>&1; then break; fi
  sleep 0.1
done
if squeue -h -j "${JOB}_1" -o '%T' | grep -q RUNNING; then
  scontrol requeue "${JOB}_1"
  echo "requeued ${JOB}_1 midway"
  # slurmctld holds a requeued job before it is eligible again (its BeginTime moves about two minutes ahead: three
  # of the last run's 4.6 min waited on it). Once the task is back in the queue, make it eligible now.
  for _ in $(seq 100); do
    if squeue -h -j "${JOB}_1" -o '%T' | grep -q PENDING; then break; fi
    sleep 0.1
  done
  scontrol update JobId="${JOB}_1" StartTime=now || true
  REQUEUED=1
else
  echo "task 1 finished before it could be requeued (raise LIMIT)"; exit 1
fi
MERGE=$(sbatch --parsable --dependency=afterok:"$JOB" --output="$WORK/merge-%j.log" \
  --wrap "$ARMCTL sweep merge $WORK/cluster/shard-* --out $WORK/merged -q")
echo "submitted merge job $MERGE (afterok:$JOB)"
for _ in $(seq 1800); do
  if ! squeue -h -j "$JOB,$MERGE" 2>/dev/null | grep -q .; then break; fi
  sleep 1
done
sacct_state() { scontrol show job "$1" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | head -1; }
echo "merge job: $(sacct_state "$MERGE")"
[ -f "$WORK/merged/results.csv" ] || { echo "no merged results.csv"; cat "$WORK"/*.log; tail -30 "$OUT"/log/*.log; exit 1; }
grep -l "Requeue\|requeue" "$OUT/log/slurmctld.log" >/dev/null && echo "slurmctld logged the requeue"
RESTARTS=$(scontrol show job "${JOB}_1" 2>/dev/null | grep -o 'Restarts=[0-9]*' | head -1 || true)
echo "task 1: ${RESTARTS:-Restarts=?}"
# The requeued task's log (appended across its two starts) says how many runs its second start found done.
RESUMED=$(grep -o 'resumed *[0-9]* runs were already done' "$WORK/task-${JOB}_1.log" | grep -o '[0-9]*' | head -1 || true)
if [ -z "$RESUMED" ] || [ "$RESUMED" -eq 0 ]; then
  echo "task 1 did not resume from its journal:"; cat "$WORK/task-${JOB}_1.log"; exit 1
fi
echo "task 1 resumed with $RESUMED runs already done"

# The same sweep unsharded, on this machine.
"$ARMCTL" sweep "$WORK/sweep.toml" --out "$WORK/single" -q
if cmp "$WORK/merged/results.csv" "$WORK/single/results.csv"; then
  echo "slurm: $SHARDS array tasks (task 1 requeued midway, resumed with $RESUMED runs done) merged by an afterok job: results.csv ($(wc -l < "$WORK/single/results.csv") lines) byte-identical to the unsharded run"
else
  echo "slurm: the merged table differs from the unsharded run"; exit 1
fi
