#!/usr/bin/env bash
# Studies on a real Slurm cluster: one node on this machine (scripts/slurm-local.sh).
#   tests/slurm_e2e.sh BINARY
# 1. `study presets/tiny.toml` over seeds 1, 2 and a two-point η_d sweep, once on this
#    machine and once with --slurm; waits (bounded) until the jobs leave the queue, checks
#    every task's state, and that cases.csv and results.csv equal the local study's in
#    every column but wall_seconds.
# 2. A second submission with one case task cancelled while it runs: the others finish,
#    the collect job is never run, `--collect` names the cancelled case, exits non-zero
#    and writes no cases.csv, and `--slurm --resume` submits that case alone; the result
#    is again the local study's.
# Job states come from `scontrol show job` (the test cluster has no slurmdbd, so no sacct;
# its slurm.conf keeps finished jobs for MinJobAge = 600 s).
# Needs slurmctld, slurmd and munge (apt-get install -y slurmctld slurmd munge).
set -euo pipefail

BIN=$(realpath "${1:?usage: $0 BINARY}")
cd "$(dirname "$0")/.."
TIMEOUT=${TIMEOUT:-600}
[ -x "$BIN" ] || { echo "FAIL: $BIN is not executable"; exit 1; }

W=$(mktemp -d "${TMPDIR:-/tmp}/spt-slurm-e2e.XXXXXX")
export SPT_SLURM_DIR=$W/cluster
started=
cleanup() {
    if [ -n "$started" ]; then scripts/slurm-local.sh stop || true; fi
    rm -rf "$W"
}
trap cleanup EXIT
fail() {
    echo "FAIL: $*"
    for f in "$W"/*/slurm/logs/*.out "$SPT_SLURM_DIR"/log/slurmctld.log; do
        [ -f "$f" ] && { echo "---- $f"; tail -n 15 "$f"; }
    done
    exit 1
}

eval "$(scripts/slurm-local.sh start)"
started=1

STUDY=(study presets/tiny.toml --seeds 1,2 --set "sweep.eta_d=[0.8, 1.0]")
now() { date +%s.%N; }
secs() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }

# The reference: the whole study in one process on this machine.
t0=$(now)
"$BIN" "${STUDY[@]}" --threads 2 --out "$W/local" --checkpoints "$W/local-ck" \
    >"$W/local.log" 2>&1 || { cat "$W/local.log"; fail "local study"; }
t_local=$(secs "$t0" "$(now)")

# job_id STAGE LOG: the id `study --slurm` printed for a stage ("cases: job 12 (...)").
job_id() { sed -n "s/^$1: job \([0-9]*\) .*/\1/p" "$2"; }
# wait_gone ID...: until none of the jobs is in the queue (array tasks count by %F).
wait_gone() {
    local deadline=$((SECONDS + TIMEOUT)) q id busy
    while ((SECONDS < deadline)); do
        q=$(squeue --noheader --format=%F)
        busy=
        for id in "$@"; do grep -qx "$id" <<<"$q" && busy=1; done
        [ -z "$busy" ] && return 0
        sleep 1
    done
    squeue
    fail "jobs $* still queued after ${TIMEOUT} s"
}
# states ID: "TASK STATE" per record of a job (TASK is - for a job that is no array).
states() {
    scontrol --oneliner show job "$1" | awk '{
        t = "-"; s = "?"
        for (i = 1; i <= NF; i++) {
            if ($i ~ /^ArrayTaskId=/) t = substr($i, 13)
            if ($i ~ /^JobState=/) s = substr($i, 10)
        }
        print t, s
    }' | sort -n
}
expect_states() { # ID WANT (lines "TASK STATE")
    local got
    got=$(states "$1")
    [ "$got" = "$2" ] || fail "job $1: states
$got
expected
$2"
}
# The CSV without its wall-clock column.
no_wall() {
    awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i != "wall_seconds") keep[i] = 1 }
        { out = ""; for (i = 1; i <= NF; i++) if (i in keep) out = out (out == "" ? "" : ",") $i
          print out }' "$1"
}
same_as_local() { # DIR
    cmp "$W/local/cases.csv" "$1/cases.csv" || fail "$1/cases.csv differs from the local study's"
    diff <(no_wall "$W/local/results.csv") <(no_wall "$1/results.csv") ||
        fail "$1/results.csv differs from the local study's (wall_seconds aside)"
    [ "$(wc -l <"$1/results.csv")" -eq 5 ] || fail "$1/results.csv: expected 4 cases"
}

# ---- 1. the whole study through Slurm
t0=$(now)
"$BIN" "${STUDY[@]}" --slurm --cpus-per-task 1 --max-parallel 2 --time 00:10:00 \
    --out "$W/slurm" >"$W/submit.log" 2>&1 || { cat "$W/submit.log"; fail "submission"; }
cat "$W/submit.log"
p=$(job_id prepare "$W/submit.log") c=$(job_id cases "$W/submit.log")
k=$(job_id collect "$W/submit.log")
[ -n "$p" ] && [ -n "$c" ] && [ -n "$k" ] || fail "three job ids expected"
grep -q "^watch: squeue -j $p,$c,$k$" "$W/submit.log" || fail "no watch command"
wait_gone "$p" "$c" "$k"
t_slurm=$(secs "$t0" "$(now)")
expect_states "$p" "0 COMPLETED
1 COMPLETED"
expect_states "$c" "0 COMPLETED
1 COMPLETED
2 COMPLETED
3 COMPLETED"
expect_states "$k" "- COMPLETED"
for s in 1-prepare 2-cases 3-collect; do
    [ -f "$W/slurm/slurm/$s.sh" ] || fail "no $s.sh"
done
same_as_local "$W/slurm"
echo "ok: the Slurm study equals the local one (local ${t_local} s, through Slurm ${t_slurm} s)"

# ---- 2. one case cancelled while it runs, then --resume
"$BIN" "${STUDY[@]}" --slurm --max-parallel 1 --out "$W/fault" \
    --checkpoints "$W/slurm/checkpoints" >"$W/fault.log" 2>&1 ||
    { cat "$W/fault.log"; fail "second submission"; }
p=$(job_id prepare "$W/fault.log") c=$(job_id cases "$W/fault.log")
k=$(job_id collect "$W/fault.log")
deadline=$((SECONDS + TIMEOUT))
until [ -n "$(squeue --noheader --states=RUNNING --jobs="${c}_1" --format=%i 2>/dev/null)" ]; do
    ((SECONDS < deadline)) || fail "case task ${c}_1 never ran"
    [ -f "$W/fault/cases/eta0.8-l10-seed2.json" ] && fail "case 1 finished before it could be cancelled"
    sleep 0.1
done
scancel "${c}_1"
wait_gone "$p" "$c" "$k"
expect_states "$c" "0 COMPLETED
1 CANCELLED
2 COMPLETED
3 COMPLETED"
expect_states "$k" "- CANCELLED"
[ -f "$W/fault/cases/eta0.8-l10-seed2.json" ] && fail "the cancelled case left a case file"
[ -f "$W/fault/cases.csv" ] && fail "cases.csv written with a case cancelled"
if "$BIN" "${STUDY[@]}" --collect "$W/fault" 2>"$W/collect.err"; then
    fail "--collect succeeded with a case missing"
fi
grep -qF "case 1 (η_d = 0.8, l = 10 m, seed 2)" "$W/collect.err" ||
    { cat "$W/collect.err"; fail "--collect did not name the missing case"; }
[ -f "$W/fault/cases.csv" ] && fail "--collect wrote cases.csv with a case missing"

"$BIN" "${STUDY[@]}" --slurm --resume --max-parallel 1 --out "$W/fault" \
    --checkpoints "$W/slurm/checkpoints" >"$W/resume.log" 2>&1 ||
    { cat "$W/resume.log"; fail "--resume"; }
cat "$W/resume.log"
grep -q "3 of 4 cases done, 1 to run" "$W/resume.log" || fail "--resume's count"
grep -q "^#SBATCH --array=1%1$" "$W/fault/slurm/2-cases.sh" || fail "--resume's case array"
grep -q "^#SBATCH --array=1%1$" "$W/fault/slurm/1-prepare.sh" || fail "--resume's seed array"
p=$(job_id prepare "$W/resume.log") c=$(job_id cases "$W/resume.log")
k=$(job_id collect "$W/resume.log")
wait_gone "$p" "$c" "$k"
expect_states "$c" "1 COMPLETED"
expect_states "$k" "- COMPLETED"
same_as_local "$W/fault"
echo "ok: a cancelled case is named by --collect and completed by --resume"
echo "PASS (tiny study, 4 cases: local ${t_local} s, through Slurm ${t_slurm} s)"
