#!/usr/bin/env bash
# Times two commits of the C++ solver against each other, interleaved, with the
# native benchmark (flipcore_bench), so that both see the same machine load.
#
#   solvers/cpp/bench/interleaved.sh [--base COMMIT] [--new COMMIT] [--repeats N] [--quick] [--out DIR]
#
# Builds solvers/cpp of each commit (git archive, Release, portable flags) into
# DIR/base and DIR/new, then runs, --repeats times (default 5) and in the order
# base, new, base, new, ...:
#   dense_blob, 1 thread and 2 threads (50 steps after 10; adaptive density
#     correction as in cases/dense_blob), and
#   dam_break_3d --refine 3.2 (1,007,237 particles), 2 threads (10 steps after 3).
# Each run writes DIR/json/SCENE.BUILD.N.json; interleaved_summary.py pools each
# scene's runs into DIR/SCENE.BUILD.json (per-stage medians over the repeats)
# and prints `flipbench bench --compare` of the pair (ratio new/base). The load
# average is printed before and after, and with each repeat the cores the other
# processes used meanwhile (all busy CPU time less the benchmark's own).
# --quick: 2 repeats of 5 steps after 1 and the dam break at refine 1 (a check
# that the script works, not a measurement).
# OMP_WAIT_POLICY defaults to passive, as the harness sets it. Only committed
# trees are timed (git archive): uncommitted changes are not in either build.
# Needs cmake, ninja, a C++17 compiler with OpenMP and python3.
set -euo pipefail

base=a0b56f1
new=HEAD
repeats=5
quick=0
out=${TMPDIR:-/tmp}/flipbench-interleaved
while [ $# -gt 0 ]; do
  case "$1" in
    --base) base=$2; shift 2 ;;
    --new) new=$2; shift 2 ;;
    --repeats) repeats=$2; shift 2 ;;
    --quick) quick=1; shift ;;
    --out) out=$2; shift 2 ;;
    *) echo "usage: $0 [--base COMMIT] [--new COMMIT] [--repeats N] [--quick] [--out DIR]" >&2; exit 2 ;;
  esac
done
case "$repeats" in ''|*[!0-9]*|0) echo "$0: --repeats must be a positive integer" >&2; exit 2 ;; esac

here=$(cd "$(dirname "$0")" && pwd)
repo=$(git -C "$here" rev-parse --show-toplevel)
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-passive}

build() {  # build LABEL COMMIT
  local label=$1 commit
  commit=$(git -C "$repo" rev-parse --verify "$2^{commit}") || { echo "$0: no commit $2" >&2; exit 2; }
  rm -rf "$out/$label"
  mkdir -p "$out/$label/src"
  git -C "$repo" archive "$commit" solvers/cpp | tar -x -C "$out/$label/src"
  cmake -S "$out/$label/src/solvers/cpp" -B "$out/$label/build" -G Ninja -DCMAKE_BUILD_TYPE=Release \
    -DFLIPBENCH_TESTS=OFF -DFLIPBENCH_BENCH=ON -DFLIPBENCH_COMMIT_ID="$commit" > "$out/$label/configure.log" 2>&1
  cmake --build "$out/$label/build" > "$out/$label/build.log" 2>&1 || { echo "$0: building $label failed, see $out/$label/build.log" >&2; exit 1; }
  echo "$commit" > "$out/$label/commit"
  echo "built $label = $commit"
}

mkdir -p "$out"
build base "$base"
build new "$new"
rm -rf "$out/json"
mkdir -p "$out/json"

if [ "$quick" = 1 ]; then
  repeats=2 steps=5 warmup=1 dam_steps=3 dam_warmup=1 refine=1
else
  steps=50 warmup=10 dam_steps=10 dam_warmup=3 refine=3.2
fi
scenes=(
  "dense_blob_t1|dense_blob --threads 1 --steps $steps --warmup $warmup"
  "dense_blob_t2|dense_blob --threads 2 --steps $steps --warmup $warmup"
  "dam_break_3d_r${refine}_t2|dam_break_3d --refine $refine --threads 2 --steps $dam_steps --warmup $dam_warmup"
)

# CPU ticks: all busy ones (/proc/stat) and this shell's waited-for children's
# (the benchmark runs), so that a repeat can say what the other processes used.
cpu_ticks() {
  local cpu user nice sys idle iowait irq softirq steal rest
  local -a self
  read -r cpu user nice sys idle iowait irq softirq steal rest < /proc/stat
  read -r -a self < /proc/$$/stat
  echo "$((user + nice + sys + irq + softirq + steal)) $((self[15] + self[16])) $(date +%s.%N)"
}

# Cores the other processes used between two cpu_ticks readings.
other_cores() {
  awk -v hz="$(getconf CLK_TCK)" -v a="$1" -v b="$2" 'BEGIN {
    split(a, x, " "); split(b, y, " ");
    printf "%.2f", ((y[1] - x[1]) - (y[2] - x[2])) / hz / (y[3] - x[3]) }'
}

echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg); OMP_WAIT_POLICY=$OMP_WAIT_POLICY; $repeats repeats"
for n in $(seq 1 "$repeats"); do
  before=$(cpu_ticks)
  for scene in "${scenes[@]}"; do
    name=${scene%%|*} args=${scene#*|}
    for label in base new; do
      # shellcheck disable=SC2086  # args is a word list
      "$out/$label/build/bench/flipcore_bench" $args --json "$out/json/$name.$label.$n.json" > /dev/null
    done
  done
  echo "  repeat $n/$repeats done (load $(cut -d' ' -f1 /proc/loadavg); other processes used $(other_cores "$before" "$(cpu_ticks)") cores)"
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"

python3 "$here/interleaved_summary.py" "$out" "$(cat "$out/base/commit")" "$(cat "$out/new/commit")" \
  "${scenes[@]%%|*}"
