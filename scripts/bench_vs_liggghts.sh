#!/usr/bin/env bash
# Our `spt-vcc bench` and LIGGGHTS on the same settled packing, side by side in one run
# (interleaved repeats), printing particle-steps per second and the ratio.
# The LIGGGHTS command line is the peer-bench one (../shared/anchors/peer-bench/README.md).
#
#   scripts/bench_vs_liggghts.sh [SIZE] [THREADS] [REPEATS]     SIZE = s | m | l (default l)
#
# Env: PEER (peer-bench folder), WORK (scratch folder, default a new temp dir),
#      CARGO_TARGET_DIR (as for cargo), BIN (a built binary: no build), EXTRA (more `spt-vcc
#      bench` arguments).
set -euo pipefail
size=${1:-l}
threads=${2:-2}
repeats=${3:-3}
root=$(cd "$(dirname "$0")/.." && pwd)
peer=${PEER:-$root/../shared/anchors/peer-bench}
work=${WORK:-$(mktemp -d /tmp/bench-vs-liggghts.XXXXXX)}
case $size in
  s) kind=box; L=0.27; nrelax=2000; nrun=10000; ours=(--box 0.27) ;;
  m) kind=box; L=0.43; nrelax=1500; nrun=4000; ours=(--box 0.43) ;;
  l) kind=cyl; L=0.76; nrelax=1000; nrun=2000; ours=(--diameter 0.76) ;;
  *) echo "size must be s, m or l" >&2; exit 2 ;;
esac

if ! command -v liggghts >/dev/null; then
  echo "installing liggghts (apt)" >&2
  apt-get update -q >&2
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends liggghts >&2
fi

# The shared folder is read-only: work on a copy.
mkdir -p "$work/runs"
cp -r "$peer/liggghts" "$peer/data_to_xyzr.py" "$work/"
mkdir -p "$work/packs"
cp "$peer/packs/${size}1.data.gz" "$work/packs/"
gunzip -kf "$work/packs/${size}1.data.gz"
python3 "$work/data_to_xyzr.py" "$work/packs/${size}1.data" "$work/packs/${size}1.txt" >&2

# BIN names a built binary; without it the script builds one (`--all-targets`, as the tests
# do: a bin-only build resolves the dependencies' features differently and rebuilds them).
if [ -z "${BIN:-}" ]; then
  (cd "$root" && cargo build --release -q --all-targets)
fi
bin=${BIN:-${CARGO_TARGET_DIR:-$root/target}/release/spt-vcc}
n=$(wc -l < "$work/packs/${size}1.txt")

echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cpus; $(date -u '+%Y-%m-%d %H:%M UTC')"
echo "packing: ${size}1 ($n particles, $kind $L), $threads threads / ranks, relax $nrelax, timed $nrun steps"
printf '%-4s %-10s %14s %12s\n' rep engine Mp-steps/s ns/p-step
best_ours=0; best_lig=0
for r in $(seq 1 "$repeats"); do
  out=$("$bin" bench --packing "$work/packs/${size}1.txt" "${ours[@]}" \
        --steps "$nrun" --relax "$nrelax" --threads "$threads" ${EXTRA:-} 2>/dev/null)
  ours_rate=$(awk '/^particle_steps_per_second:/{print $2}' <<<"$out")
  log="$work/runs/liggghts_${size}_t${threads}_r$r.log"
  (cd "$work/liggghts" && mpirun --allow-run-as-root --oversubscribe -np "$threads" liggghts \
     -in in.bench -var data "../packs/${size}1.data" -var kind "$kind" -var L "$L" \
     -var nrelax "$nrelax" -var nrun "$nrun" -log "$log" >/dev/null)
  # The second "Loop time" is the timed run.
  loop=$(awk '/^Loop time of/{t=$4} END{print t}' "$log")
  lig_rate=$(awk -v n="$n" -v s="$nrun" -v t="$loop" 'BEGIN{printf "%.0f", n*s/t}')
  for e in ours:$ours_rate liggghts:$lig_rate; do
    printf '%-4s %-10s %14.2f %12.1f\n' "$r" "${e%%:*}" "$(awk -v x="${e#*:}" 'BEGIN{print x/1e6}')" \
      "$(awk -v x="${e#*:}" 'BEGIN{print 1e9/x}')"
  done
  printf '%-4s %-10s %14.2fx\n' "$r" ratio "$(awk -v a="$ours_rate" -v b="$lig_rate" 'BEGIN{print a/b}')"
  best_ours=$(awk -v a="$best_ours" -v b="$ours_rate" 'BEGIN{print (b>a)?b:a}')
  best_lig=$(awk -v a="$best_lig" -v b="$lig_rate" 'BEGIN{print (b>a)?b:a}')
done
echo "best of $repeats: ours $(awk -v x="$best_ours" 'BEGIN{printf "%.2f", x/1e6}') M/s, liggghts $(awk -v x="$best_lig" 'BEGIN{printf "%.2f", x/1e6}') M/s, ratio $(awk -v a="$best_ours" -v b="$best_lig" 'BEGIN{printf "%.2f", a/b}')x"
echo "logs: $work/runs"
