#!/usr/bin/env bash
# CI: the LIGGGHTS cross-check (docs/crosscheck.md) on the small peer packing s1, from the
# preloaded start (the lid to 0.4 % strain, held still for 10,000 steps with drag, then the
# compared 0.3 % with drag 2 N s/m in both codes). Fails if the largest relative lid-stress
# deviation exceeds TOL (the 2 % asked of the larger packings) or the end coordination
# numbers differ by more than ZTOL.
#
#   tests/crosscheck_s1.sh            Env: PACK, STRAIN (compared strain, 0.003), PRELOAD
#                                     (0.004), DRAG (2), RATE (0.07), TOL (0.02), ZTOL
#                                     (0.02), WORK, and the script's own (RANKS, ...).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
# The small peer packing ships with the tests (the benchmark anchors' s1, unchanged).
pack=${PACK:-$root/tests/fixtures/peer/s1.data.gz}
strain=${STRAIN:-0.003}
tol=${TOL:-0.02}
ztol=${ZTOL:-0.02}
[ -f "$pack" ] || { echo "crosscheck_s1: peer packing $pack not found" >&2; exit 1; }
work=${WORK:-$(mktemp -d /tmp/crosscheck-s1.XXXXXX)}
start=$SECONDS
out=$(WORK=$work PARALLEL=${PARALLEL:-1} THREADS=${THREADS:-1} RATE=${RATE:-0.07} \
  PRELOAD=${PRELOAD:-0.004} DRAG=${DRAG:-2} \
  "$root/scripts/crosscheck_liggghts.sh" "$pack" "$strain")
grep -E '^(#|inertial|coordination|liggghts|worst|max_relative)' <<<"$out"
x=$(awk '/^max_relative_stress_deviation:/{print $2}' <<<"$out")
z=$(awk '/^coordination_relative_difference:/{print $2}' <<<"$out")
echo "crosscheck_s1: X = $x (tolerance $tol), coordination difference $z (tolerance $ztol), $((SECONDS - start)) s"
awk -v x="$x" -v t="$tol" -v z="$z" -v zt="$ztol" 'BEGIN{
  if (x == "" || z == "") { print "crosscheck_s1: FAIL (no result)"; exit 1 }
  if (x > t) { print "crosscheck_s1: FAIL (stress deviation)"; exit 1 }
  if (z < 0) z = -z
  if (z > zt) { print "crosscheck_s1: FAIL (coordination)"; exit 1 }
  print "crosscheck_s1: ok" }'
