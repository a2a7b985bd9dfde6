#!/usr/bin/env bash
# A/B of two or more spt-vcc binaries on one packing, interleaved (A B A B …) so that the
# host's slow minutes hit both alike; prints each run and each binary's best and median.
# Checks first that every binary gives the same bits on `tiny` (blows.csv), unless BITS=0;
# with FULL=CHECKPOINT_FOLDER also on the first 10 ms of the full-scale η_d = 1 blow
# (`presets/paper.toml` from its installed checkpoint; ≈ 15 s a binary once installed).
#
#   scripts/ab.sh [-r REPEATS] [-t THREADS] [-s SIZE] BIN_A BIN_B [BIN ...]   SIZE = s | m | l
#
# Keep a baseline with `cp $CARGO_TARGET_DIR/release/spt-vcc /somewhere/spt-vcc-BASE` before
# building the change. A binary built with `--features phase-timers` also prints µs per step
# for each part of the step (EXTRA=-v shows those lines).
set -euo pipefail
repeats=4 threads=2 size=l
while getopts "r:t:s:" o; do
  case $o in
    r) repeats=$OPTARG ;;
    t) threads=$OPTARG ;;
    s) size=$OPTARG ;;
    *) exit 2 ;;
  esac
done
shift $((OPTIND - 1))
[ $# -ge 2 ] || { echo "usage: $0 [-r N] [-t THREADS] [-s s|m|l] BIN_A BIN_B [BIN ...]" >&2; exit 2; }
root=$(cd "$(dirname "$0")/.." && pwd)
peer=${PEER:-$root/../shared/anchors/peer-bench}
work=${WORK:-$(mktemp -d /tmp/ab.XXXXXX)}
case $size in
  s) ours=(--box 0.27) ;;
  m) ours=(--box 0.43) ;;
  l) ours=(--diameter 0.76) ;;
  *) echo "size must be s, m or l" >&2; exit 2 ;;
esac
pack=$work/${size}1.txt
if [ ! -s "$pack" ]; then
  gunzip -c "$peer/packs/${size}1.data.gz" > "$work/${size}1.data"
  python3 "$peer/data_to_xyzr.py" "$work/${size}1.data" "$pack" >&2
fi

# same_bits WHAT RUN_ARGS...: every binary runs `run RUN_ARGS`; their blows.csv must agree.
same_bits() {
  local what=$1 b out_dir
  shift
  for b in "${bins[@]}"; do
    out_dir=$work/bits-$(basename "$b")
    rm -rf "$out_dir"
    "$b" run "$@" --quiet --out "$out_dir" 2>/dev/null
    md5sum < "$out_dir/blows.csv" | cut -c1-32
  done | sort -u | awk -v what="$what" 'END {
    if (NR != 1) { print what ": blows.csv differs between the binaries" > "/dev/stderr"; exit 1 }
    print "same bits on " what ": " $1 }'
}
bins=("$@")
# Results and output folders are keyed by file name: two binaries called alike would mix.
dup=$(for b in "${bins[@]}"; do basename "$b"; done | sort | uniq -d)
[ -z "$dup" ] || { echo "two binaries are both called $dup: copy one under another name" >&2; exit 2; }
if [ "${BITS:-1}" != 0 ]; then
  same_bits tiny "$root/presets/tiny.toml" --no-checkpoints
  if [ -n "${FULL:-}" ]; then
    same_bits "the 10 ms full-scale blow" "$root/presets/paper.toml" --checkpoints "$FULL" \
      --set blow.max_duration=0.01
  fi
fi
: > "$work/ab.txt"

echo "$(date -u '+%Y-%m-%d %H:%M UTC'), ${size}1, $threads threads, $repeats repeats"
for r in $(seq 1 "$repeats"); do
  for b in "${bins[@]}"; do
    out=$("$b" bench --packing "$pack" "${ours[@]}" --threads "$threads" 2>&1)
    ns=$(awk '/^ns_per_particle_step:/{print $2}' <<<"$out")
    echo "run $r $(basename "$b") $ns"
    if [ "${EXTRA:-}" = -v ]; then grep -E 'µs/step' <<<"$out" | sed 's/^/    /' || true; fi
    echo "$(basename "$b") $ns" >> "$work/ab.txt"
  done
done
echo "binary best median (ns per particle-step)"
for b in "${bins[@]}"; do
  n=$(basename "$b")
  awk -v n="$n" '$1 == n {print $2}' "$work/ab.txt" | sort -g |
    awk -v n="$n" '{x[NR] = $1} END {m = (NR % 2) ? x[(NR + 1) / 2] : (x[NR / 2] + x[NR / 2 + 1]) / 2; printf "%s %.2f %.2f\n", n, x[1], m}'
done
