#!/usr/bin/env bash
# Same problem in our code and in LIGGGHTS, curves compared (docs/crosscheck.md): a peer
# packing in its rigid frictionless container, seated under the lid at TARGET and then
# opened (every contact, by shrinking the spheres a hair; once, by `crosscheck prepare`:
# a data file carries no contact history, so both codes start with no contacts), then
# compressed by the rigid frictionless lid moving down at constant speed, without gravity
# and without damping, rotation blocked, the same Hertz–Mindlin law, Δt and material.
#
#   scripts/crosscheck_liggghts.sh PACK [STRAIN]
#     PACK    a peer packing, e.g. /work/shared/anchors/peer-bench/packs/m1.data.gz
#             (s1/m1: square box 0.27/0.43 m; l1: cylinder D 0.76 m; other names need KIND, L)
#     STRAIN  lid strain to reach, of the seated lid height (default 0.005)
#
# Prints both lid stress–strain curves as CSV, the coordination numbers at the end, and last
# `max_relative_stress_deviation: X` over the strains above SKIP from where LIGGGHTS' lid
# stress first reaches SKIP_STRESS (the contacts re-form over the first tenths of a percent).
#
# Env: WORK (scratch folder, default a new temp dir; a seated state found there is reused),
#      RATE (lid strain rate, 1/s; default 0.035), DT (2e-6 s), NOUT (sample every, 500),
#      SKIP (5e-4), SKIP_STRESS (1e4 Pa), TARGET (seating stress, 1e5 Pa),
#      PREP_THREADS (ours, seating: 2), RANKS (LIGGGHTS MPI ranks, 1: two lose much of
#      their gain while another process is busy), THREADS (ours, 2), PARALLEL=1 (our side
#      beside LIGGGHTS instead of after it; with THREADS=1), E (LIGGGHTS restitution, 1.0), DAMPING (our local damping, 0),
#      INTEGRATOR (LIGGGHTS, nve; nve/sphere frees rotation, a control), SLOW=1 (also run
#      both at RATE/2 and compare each code with itself), SVG (plot, default in WORK),
#      KIND (box | cyl), L (box side or cylinder diameter), CARGO_TARGET_DIR (as for cargo),
#      SHEAR (our control variants of the shear history: total and/or project, comma
#      separated; their files get a suffix, and the LIGGGHTS run in WORK is reused),
#      PRELOAD (a preloaded start: the lid first compresses to this strain at PRE_RATE,
#      default 0.07 1/s, then stands still for HOLD steps, default 10000, with viscous drag
#      HOLD_DRAG, default 20 N s/m, in both codes; STRAIN is then the compared strain past
#      it, RATE and SLOW apply to the compared stage only, and the deviation is counted
#      from the preload's end).
# A run found in WORK with the same parameters is not repeated.
set -euo pipefail
pack=${1:?usage: crosscheck_liggghts.sh PACK [STRAIN]}
strain=${2:-0.005}
root=$(cd "$(dirname "$0")/.." && pwd)
work=${WORK:-$(mktemp -d /tmp/crosscheck.XXXXXX)}
rate=${RATE:-0.035}
dt=${DT:-2e-6}
nout=${NOUT:-500}
skip=${SKIP:-5e-4}
skip_stress=${SKIP_STRESS:-1e4}
target=${TARGET:-1e5}
ranks=${RANKS:-1}
threads=${THREADS:-2}
e=${E:-1.0}
damping=${DAMPING:-0}
drag=${DRAG:-0}
# The start (docs/crosscheck.md): open (seated with friction, every contact then opened) or
# closed (seated without friction, contacts kept; such a seating creeps on for long).
case ${SEAT:-open} in
  open) seat_args=(--seat-friction 0.28 --open) ;;
  closed) seat_args=(--seat-friction 0) ;;
  *) echo "SEAT must be open or closed" >&2; exit 2 ;;
esac
integrator=${INTEGRATOR:-nve}
# Our control variants of the shear history (docs/crosscheck.md): total, project.
SHEAR=${SHEAR:-}
shear=()
for f in ${SHEAR//,/ }; do
  case $f in
    total) shear+=(--shear-total) ;;
    project) shear+=(--shear-project-only) ;;
    *) echo "SHEAR: total and/or project" >&2; exit 2 ;;
  esac
done
v_tag=${SHEAR:+-shear-${SHEAR//,/-}}
name=$(basename "$pack")
name=${name%%.*}
case $name in
  s1) kind=box; L=0.27 ;;
  m1) kind=box; L=0.43 ;;
  l1) kind=cyl; L=0.76 ;;
  *) kind=${KIND:?KIND and L needed for $name}; L=${L:?} ;;
esac
kind=${KIND:-$kind}
L=${L:-}
case $kind in
  box) ours_c=(--box "$L") ;;
  cyl) ours_c=(--diameter "$L") ;;
  *) echo "KIND must be box or cyl" >&2; exit 2 ;;
esac
svg=${SVG:-$work/crosscheck-$name.svg}
preload=${PRELOAD:-}
hold=${HOLD:-10000}
hold_drag=${HOLD_DRAG:-20}
pre_rate=${PRE_RATE:-0.07}

if ! command -v liggghts >/dev/null; then
  echo "installing liggghts (apt)" >&2
  apt-get update -q >&2
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends liggghts >&2
fi
(cd "$root" && cargo build --release -q --example crosscheck)
x=${CARGO_TARGET_DIR:-$root/target}/release/examples/crosscheck
mkdir -p "$work/lig"
cp "$root"/scripts/crosscheck/{in.compress,walls_box.lig,walls_cyl.lig} "$work/lig/"

# The seated state, shared by both codes (made once per WORK, pack and target).
seat=$work/seated-$name-$target-${SEAT:-open}
if [ ! -s "$seat.txt" ]; then
  case $pack in
    *.gz) gunzip -c "$pack" > "$work/$name.data" ;;
    *) cp "$pack" "$work/$name.data" ;;
  esac
  "$x" prepare --data "$work/$name.data" "${ours_c[@]}" --target "$target" --threads "${PREP_THREADS:-2}" "${seat_args[@]}" \
    --out-data "$seat.data" --out-xyzr "$seat.xyzr" --out-stl "$seat.stl" > "$seat.tmp"
  mv "$seat.tmp" "$seat.txt"
fi
h0=$(awk '/^lid_height:/{print $2}' "$seat.txt")
area=$(awk '/^lid_area:/{print $2}' "$seat.txt")
# The preloaded start's stages, the same in both codes (none without PRELOAD).
ours_pre=()
lig_pre=()
if [ -n "$preload" ]; then
  vpre=$(awk -v r="$pre_rate" -v h="$h0" 'BEGIN{printf "%.10e", r*h}')
  npre=$(awk -v e="$preload" -v h="$h0" -v v="$vpre" -v dt="$dt" 'BEGIN{printf "%d", e*h/(v*dt)+0.5}')
  ours_pre=(--before "$vpre:$npre:0" --before "0:$hold:$hold_drag")
  lig_pre=(-var npre "$npre" -var vpre "$vpre" -var nhold "$hold" -var chold "$hold_drag")
  # Counted from the preload's end (the hold's samples sit at that strain).
  skip=$(awk -v n="$npre" -v v="$vpre" -v dt="$dt" -v h="$h0" 'BEGIN{printf "%.10e", n*v*dt/h*(1+1e-9)}')
  skip_stress=0
fi

mpi=()
if [ "$ranks" -gt 1 ]; then mpi=(mpirun --allow-run-as-root --oversubscribe -np "$ranks"); fi

# One compression in both codes at strain rate $1; tag $2.
compress() {
  local r=$1 tag=$2 v steps
  v=$(awk -v r="$r" -v h="$h0" 'BEGIN{printf "%.10e", r*h}')
  steps=$(awk -v e="$strain" -v h="$h0" -v v="$v" -v dt="$dt" 'BEGIN{printf "%d", e*h/(v*dt)+0.5}')
  local t0=$SECONDS t1 t2 pid= lkey okey lt otag=$tag$v_tag
  # A run already in WORK with the same parameters is reused (control runs of our side
  # share the LIGGGHTS run).
  lkey="$v $dt $steps $nout $e $integrator $ranks $drag ${lig_pre[*]}"
  okey="$v $dt $steps $nout $damping $drag ${shear[*]} ${ours_pre[*]}"
  ours() {
    if [ "$(cat "$work/ours-$otag.key" 2>/dev/null)" = "$okey" ]; then return; fi
    "$x" run --packing "$seat.xyzr" "${ours_c[@]}" --lid "$h0" --speed "$v" --dt "$dt" \
      --steps "$steps" --every "$nout" --damping "$damping" --drag "$drag" --threads "$threads" --skip "$skip" --skip-stress "$skip_stress" \
      "${shear[@]}" "${ours_pre[@]}" --out "$work/ours-$otag.csv" > "$work/ours-$otag.txt" 2> "$work/ours-$otag.err"
    echo "$okey" > "$work/ours-$otag.key"
  }
  if [ "${PARALLEL:-0}" = 1 ]; then ours & pid=$!; fi
  if [ "$(cat "$work/lig-$tag.key" 2>/dev/null)" != "$lkey" ]; then
    (cd "$work/lig" && "${mpi[@]}" liggghts -in in.compress -var data "$seat.data" -var kind "$kind" \
       -var L "$L" -var lid "$seat.stl" -var H0 "$h0" -var A "$area" -var v "$v" -var dt "$dt" \
       -var nrun "$steps" -var nout "$nout" -var e "$e" -var drag "$drag" -var integrator "$integrator" \
       -var curve "$work/lig-$tag.txt" -var final "$work/lig-$tag.dump" "${lig_pre[@]}" \
       -log "$work/lig-$tag.log" > "$work/lig-$tag.screen")
    echo "$lkey" > "$work/lig-$tag.key"
  fi
  t1=$SECONDS
  if [ -n "$pid" ]; then wait "$pid"; else ours; fi
  t2=$SECONDS
  # Every stage's run prints its own loop time.
  lt=$(awk '/^Loop time of/{t+=$4} END{printf "%d", t}' "$work/lig-$tag.log")
  echo "# $tag: lid speed $v m/s, $steps steps; run time LIGGGHTS $lt s, ours $(awk '/steps in/{print $5}' "$work/ours-$otag.err") s (this call $((t2 - t0)) s)"
}

echo "# pack $name ($kind $L), seated at $(awk '/^seated_stress:/{print $2}' "$seat.txt") Pa (coordination $(awk '/^seated_coordination:/{print $2}' "$seat.txt")), start ${SEAT:-open}: $(grep '^radius_shrink:' "$seat.txt" || true), coordination $(awk '/^start_coordination:/{print $2}' "$seat.txt"), lid at $h0 m"
if [ -n "$preload" ]; then
  echo "# preloaded start: strain $preload at $pre_rate 1/s ($npre steps), then $hold steps with the lid still and drag $hold_drag N s/m; compared from strain $skip"
fi
echo "# strain $strain at rate $rate 1/s, dt $dt s, LIGGGHTS e $e ($integrator), our local damping $damping, viscous drag $drag N s/m in both, shear history ${SHEAR:-model}"
compress "$rate" base
curves=(--curve "ours=$work/ours-base$v_tag.csv" --curve "liggghts=$work/lig-base.txt")
if [ "${SLOW:-0}" = 1 ]; then
  compress "$(awk -v r="$rate" 'BEGIN{print r/2}')" slow
  curves+=(--curve "ours, lid half as fast=$work/ours-slow$v_tag.csv" --curve "liggghts, lid half as fast=$work/lig-slow.txt")
fi
"$x" compare "${curves[@]}" --skip "$skip" --skip-stress "$skip_stress" --svg "$svg" \
  --title "$name: lid stress vs strain, ours and LIGGGHTS" > "$work/compare.txt"
grep -v '^max_relative_stress_deviation:' "$work/compare.txt"
grep '^inertial_number' "$work/ours-base$v_tag.txt"
lig_z=$(awk '/^liggghts_coordination:/{print $2}' "$work/lig-base.screen")
lig_z2=$("$x" coord "$work/lig-base.dump" | awk '{print $2}')
our_z=$(awk '/^coordination:/{print $2}' "$work/ours-base$v_tag.txt")
echo "coordination_ours: $our_z"
echo "coordination_liggghts: $lig_z2 (its compute contact/atom: $lig_z)"
awk -v a="$our_z" -v b="$lig_z2" 'BEGIN{printf "coordination_relative_difference: %.5f\n", (a-b)/b}'
grep '^liggghts_rotational_ke:' "$work/lig-base.screen"
if [ "${SLOW:-0}" = 1 ]; then
  for c in "ours $work/ours-slow$v_tag.csv $work/ours-base$v_tag.csv" \
    "liggghts $work/lig-slow.txt $work/lig-base.txt"; do
    set -- $c
    echo "slow_lid_${1}_$("$x" compare --curve "slow=$2" --curve "base=$3" --skip "$skip" --skip-stress "$skip_stress" | grep '^max_relative')"
  done
  echo "slow_lid_ours_vs_liggghts_$("$x" compare --curve "ours=$work/ours-slow$v_tag.csv" --curve "liggghts=$work/lig-slow.txt" --skip "$skip" --skip-stress "$skip_stress" | grep '^max_relative')"
fi
echo "# files: $work (plot $svg)"
grep '^max_relative_stress_deviation:' "$work/compare.txt"
