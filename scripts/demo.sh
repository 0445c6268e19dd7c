#!/usr/bin/env bash
# The README's main command: installs the dependencies, builds the host tools, simulates a wearer with
# arbitrarily strapped IMUs, and replays the recording through the same core the firmware runs,
# showing the zero pose, the axes being found and the angles against the simulator's truth, and draws
# them with elbow-plot (it prints the figure's path).
#   scripts/demo.sh [--seed N] [--duration S] [--side left|right] [--real]
#   --real additionally replays the real two-IMU arm recording in ../shared/data/arm/.
set -euo pipefail
cd "$(dirname "$0")/.."
seed=1; duration=40; side=right; real=0
while [ $# -gt 0 ]; do
  case "$1" in
    --seed) seed="$2"; shift 2 ;;
    --duration) duration="$2"; shift 2 ;;
    --side) side="$2"; shift 2 ;;
    --real) real=1; shift ;;
    -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
    *) echo "demo.sh: unknown option '$1' (try --help)" >&2; exit 2 ;;
  esac
done
bash scripts/install-deps.sh
cmake --preset host-release > /dev/null
cmake --build --preset host-release --target elbow-sim elbow-replay -j "$(nproc)"
bin=build/host-release/tools
out=$(mktemp -d "${TMPDIR:-/tmp}/elbowcal-demo.XXXXXX")

echo
echo "== simulating ${duration} s, seed ${seed}, ${side} arm: random sensor mounting, 3 s still zero pose, then motion"
"$bin/elbow-sim" -o "$out/recording.csv" --duration "$duration" --seed "$seed" --side "$side"
echo
echo "== replaying through the core (every 2 s shown; full output in $out/angles.csv)"
"$bin/elbow-replay" "$out/recording.csv" -o "$out/angles.csv" --side "$side" \
  --summary-json "$out/summary.json" 2> "$out/summary.txt"
python3 scripts/show_output.py "$out/angles.csv" "$out/recording.csv"
echo
cat "$out/summary.txt"
echo
echo "== figure (elbow-plot, docs/plot.md): the axes converging onto the truth, the angles, state and quality"
tools/plot/elbow_plot.py "$out/angles.csv" "$out/recording.csv" --summary "$out/summary.json" \
  -o "$out/figure.png" > /dev/null
echo "figure: $out/figure.png"

if [ "$real" = 1 ]; then
  real_csv=../shared/data/arm/qmt_right_arm.csv
  if [ -f "$real_csv" ]; then
    echo
    echo "== replaying the real recording $real_csv (6D, no ground truth)"
    "$bin/elbow-replay" "$real_csv" -o "$out/real_angles.csv" --side right \
      --summary-json "$out/real_summary.json" 2> "$out/real_summary.txt"
    python3 scripts/show_output.py "$out/real_angles.csv"
    cat "$out/real_summary.txt"
    tools/plot/elbow_plot.py "$out/real_angles.csv" "$real_csv" --summary "$out/real_summary.json" \
      -o "$out/real_figure.png" > /dev/null
    echo "figure: $out/real_figure.png"
  else
    echo "demo.sh: $real_csv not found, skipping the real recording" >&2
  fi
fi
