#!/usr/bin/env bash
# End-to-end TUI test in a real terminal (tmux, 100x30):
#   tests/tmux_e2e.sh BINARY PRESETS_DIR
# Starts `BINARY tui --presets-dir PRESETS_DIR`; with the shipped presets it checks the
# picker's first rows (tiny, then quick, then the quick studies; the full-scale ones marked)
# and that finding `quick` selects quick, not quick-confinement. Then it picks the preset
# named `tiny`, sets η_d to 0.9, runs it, checks the slice's colour legend, waits (bounded)
# for its blow row, quits, and checks the exit status and that the terminal is back in
# cooked mode. Override the arguments with TUI_ARGS.
# Example: tests/tmux_e2e.sh target/release/examples/tui_fake tests/fixtures/presets
set -euo pipefail

BINARY=${1:?usage: $0 BINARY PRESETS_DIR}
PRESETS_DIR=${2:?usage: $0 BINARY PRESETS_DIR}
TIMEOUT=${TIMEOUT:-120}
TUI_ARGS=${TUI_ARGS:-tui --presets-dir $(printf %q "$PRESETS_DIR")}
SESSION="spt-e2e-$$"
LOG=$(mktemp)

command -v tmux >/dev/null || { echo "SKIP: tmux not installed"; exit 77; }
[ -x "$BINARY" ] || { echo "FAIL: $BINARY is not executable"; exit 1; }

cleanup() { tmux kill-session -t "$SESSION" 2>/dev/null || true; rm -f "$LOG"; }
trap cleanup EXIT

screen() { tmux capture-pane -p -t "$SESSION"; }
fail() {
    echo "FAIL: $*"
    echo "---- screen ----"
    screen || true
    exit 1
}
# wait_for REGEX SECONDS: poll the screen until it matches.
wait_for() {
    local deadline=$((SECONDS + $2))
    while ((SECONDS < deadline)); do
        if screen | grep -Eq -- "$1"; then return 0; fi
        sleep 0.2
    done
    return 1
}

# The pane stays alive after the TUI exits so we can read EXIT= and stty.
tmux new-session -d -s "$SESSION" -x 100 -y 30 \
    "sh -c '$(printf %q "$BINARY") $TUI_ARGS; echo EXIT=\$?; stty -a; sleep 600'"

wait_for 'Presets' 20 || fail "picker did not appear"
checked="picked tiny"
if [ -f "$PRESETS_DIR/quick.toml" ]; then
    checked="picker's first rows, exact find, picked tiny"
    wait_for '▶ tiny +tiny\.toml' 5 || fail "the picker does not open on tiny"
    # The list's first rows, in order: each entry is a name line and a description line.
    firsts=$(screen | grep -Eo '^│(▶| ) [a-z-]+  ' | sed -E 's/^│(▶| ) //; s/ +$//' | head -5 | tr '\n' ' ')
    [ "$firsts" = "tiny quick quick-energy quick-rod-length quick-rod-length-wave " ] \
        || fail "first rows are '$firsts'"
    screen | grep -Eq 'paper-confinement +full scale ≈' || fail "paper-confinement not marked full scale"
    # Exact name first: /quick selects quick, not the quick-* studies listed after it.
    tmux send-keys -t "$SESSION" / q u i c k Enter
    wait_for '▶ quick +quick\.toml' 5 || fail "/quick did not select quick"
else
    echo "note: $PRESETS_DIR has no quick.toml; picker order and exact find not checked"
fi
# Find `tiny` by name, then open it.
tmux send-keys -t "$SESSION" / t i n y Enter
wait_for '▶ tiny' 5 || fail "could not select tiny"
tmux send-keys -t "$SESSION" Enter
wait_for 'preset: tiny' 5 || fail "editor did not open tiny"
# η_d is the first row: Enter, type, Enter.
tmux send-keys -t "$SESSION" Enter 0 . 9 Enter
wait_for 'η_d dynamic efficiency +0\.900' 5 || fail "η_d not set to 0.9"
tmux send-keys -t "$SESSION" r
# The slice's legend: quantity, the five colours, the top of the scale in m/s.
wait_for 'speed 0 █████ [0-9.e+-]+ m/s' "$TIMEOUT" || fail "no colour legend under the slice"
# A blow row: run 1, blow 1, η_d 0.900.
wait_for '│1 +1 +0\.900 ' "$TIMEOUT" || fail "no blow row within ${TIMEOUT}s"
tmux send-keys -t "$SESSION" q
sleep 0.5
if screen | grep -q 'Quit?'; then tmux send-keys -t "$SESSION" y; fi
wait_for '^EXIT=' 30 || fail "TUI did not exit"

screen >"$LOG"
status=$(grep -Eo '^EXIT=[0-9]+' "$LOG" | head -1 | cut -d= -f2)
[ "$status" = 0 ] || fail "exit status $status"
# Cooked mode: canonical input and echo on again (stty prints -icanon/-echo when off).
grep -Eq '(^| )icanon( |$)' "$LOG" || fail "terminal left without icanon"
grep -Eq '(^| )echo( |$)' "$LOG" || fail "terminal left without echo"
echo "PASS: $checked, set η_d = 0.9, ran a blow with the slice legend, quit with status 0, terminal restored"
