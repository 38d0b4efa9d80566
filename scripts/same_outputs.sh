#!/usr/bin/env bash
# Byte-identical output check between two armctl binaries (e.g. before and after a refactoring):
#   bash scripts/same_outputs.sh OLD_ARMCTL NEW_ARMCTL
# Runs the bundled scenarios through run, compare, certify, check-model, dynamics and a sweep with each binary,
# drops the fields that hold wall time, and diffs every JSON and CSV file; a few of them again with figures, whose
# report.html, PNG and SVG files are diffed too. Exit 0 when all are identical.
set -euo pipefail
old=$(realpath "$1")
new=$(realpath "$2")
cd "$(dirname "$0")/.."
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# Wall-time fields, removed before comparing.
strip() {
  python3 - "$1" <<'EOF'
import json, sys
p = sys.argv[1]
def clean(v):
    if isinstance(v, dict):
        return {k: clean(x) for k, x in v.items()
                if k not in ("wall_s", "wall_time_s", "runs_per_s", "wall_ms")}
    if isinstance(v, list):
        return [clean(x) for x in v]
    return v
d = json.load(open(p))
json.dump(clean(d), open(p, "w"), indent=1, sort_keys=True)
EOF
}

produce() {
  local bin=$1 out=$2
  mkdir -p "$out"
  for s in thesis scenarios/*.toml; do
    local n
    n=$(basename "$s" .toml)
    "$bin" run "$s" -q --no-figures --out "$out/run-$n"
    rm -f "$out/run-$n/report.html"
    "$bin" certify "$s" --json --no-figures --out "$out/certify-$n" > "$out/certify-$n.json"
  done
  "$bin" certify --simulate --json --no-figures --out "$out/certify-sim" > "$out/certify-sim.json"
  rm -f "$out/certify-sim/report.html"
  "$bin" compare -q --no-figures --out "$out/compare"
  find "$out/compare" -name report.html -delete
  "$bin" check-model --json > "$out/check-model-thesis.json"
  "$bin" check-model scenarios/ur5-quintic.toml --json > "$out/check-model-ur5.json"
  for r in ur5 planar2 double_pendulum; do
    "$bin" dynamics --urdf "assets/urdf/$r.urdf" --states "assets/reference/$r.json" --out "$out/dynamics-$r.json" > /dev/null
  done
  "$bin" sweep scenarios/sweeps/thesis-gains.toml -q --no-figures --out "$out/sweep"
  rm -rf "$out/sweep/chunks" "$out/sweep/report.html"
  # With figures and report.html (they hold no wall time): a run of the thesis and of the Panda, compare,
  # certify --simulate, a grid sweep and a Monte Carlo sweep.
  "$bin" run -q --out "$out/fig-run"
  "$bin" run scenarios/panda-circle.toml -q --out "$out/fig-panda"
  "$bin" compare -q --out "$out/fig-compare"
  "$bin" certify --simulate --out "$out/fig-certify" > /dev/null
  "$bin" sweep scenarios/sweeps/thesis-gains.toml -q --out "$out/fig-sweep" > /dev/null
  "$bin" sweep scenarios/sweeps/thesis-montecarlo.toml -q --out "$out/fig-mc" > /dev/null
  rm -rf "$out"/fig-*/chunks
  # The sweep reports' throughput row is wall time.
  sed -i -E 's#<tr><th>throughput</th><td>[^<]*</td></tr>##' "$out"/fig-*/report.html
  while IFS= read -r -d '' f; do
    strip "$f"
  done < <(find "$out" -name '*.json' -print0)
}

# Both write to the same path (it appears in re-run commands), then move aside.
produce "$old" "$work/out" && mv "$work/out" "$work/old"
produce "$new" "$work/out" && mv "$work/out" "$work/new"
if diff -r "$work/old" "$work/new" > "$work/diff.txt"; then
  echo "identical: $(find "$work/new" -type f | wc -l) files (JSON without wall times, CSV, report.html, PNG, SVG)"
else
  cut -c1-300 "$work/diff.txt" | head -50
  echo "outputs differ"
  exit 1
fi
