#!/usr/bin/env bash
# armctl, dynibo and Pinocchio C++ timed in one run on the same robots and seeded states, then one table.
#
#   bash scripts/peers/bench_peers.sh            # everything (about 15 minutes on 2 cores)
#   QUICK=1 bash scripts/peers/bench_peers.sh    # shorter criterion runs
#
# Pinocchio comes from the `pin` wheel (plus the Eigen and urdfdom headers it leaves out); the timing program is
# compiled with -O3 for the baseline x86-64 target, the target armctl's own numbers use. (-march=native builds
# crash in the wheel's URDF parser: its library was built with another Eigen alignment.) Output: target/peers/
# (pinocchio.json and criterion.jsonl with every round's medians, table.md).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
out="$root/target/peers"
mkdir -p "$out"
py=python3

if ! $py -c "import cmeel, pinocchio" 2>/dev/null || [ ! -d "$($py -c 'import cmeel; print(cmeel.__path__[0])')/../cmeel.prefix/include/eigen3" ]; then
    $py -m pip install -q "pin==4.1.0" "cmeel-eigen==3.4.1" "cmeel-urdfdom-headers==3.0.0"
fi
prefix="$($py -c 'import cmeel, os; print(os.path.realpath(os.path.join(cmeel.__path__[0], "..", "cmeel.prefix")))')"

bin="$out/pinocchio_timing"
if [ ! -x "$bin" ] || [ "$root/scripts/peers/pinocchio_timing.cpp" -nt "$bin" ]; then
    echo "building the Pinocchio timing program (about 2 minutes) ..." >&2
    g++ -std=c++17 -O3 -DNDEBUG -w \
        -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS \
        -DBOOST_FUSION_INVOKE_MAX_ARITY=12 \
        -I"$prefix/include" -I"$prefix/include/eigen3" -I"$prefix/include/urdfdom_headers" -I"$prefix/include/urdfdom" \
        "$root/scripts/peers/pinocchio_timing.cpp" -o "$bin" \
        -L"$prefix/lib" -Wl,-rpath,"$prefix/lib" \
        -lpinocchio_parsers -lpinocchio_default -lurdfdom_model -lconsole_bridge -lboost_filesystem -lboost_serialization
fi


# The machine may be shared, so the engines take turns: three rounds of (Pinocchio, then criterion's armctl and
# dynibo groups), and the table takes each entry's fastest median over the rounds, the same rule for all three.
pinocchio() {
    for spec in "planar2 tip" "ur5 tool0" "panda panda_hand_tcp" "dual_panda right_panda_hand_tcp"; do
        set -- $spec
        "$bin" "$1" "$root/assets/urdf/$1.urdf" "$2"
    done
}
extra=()
if [ "${QUICK:-0}" = 1 ]; then extra=(--warm-up-time 0.5 --measurement-time 1); fi
: >"$out/pinocchio.json"
: >"$out/criterion.jsonl"
for round in 1 2 3; do
    echo "round $round/3: Pinocchio ..." >&2
    pinocchio >>"$out/pinocchio.json"
    echo "round $round/3: criterion (armctl, dynibo) ..." >&2
    (cd "$root/bench/peers" && cargo bench --bench peers -- "${extra[@]}" >"$out/criterion.log" 2>&1)
    $py "$root/scripts/peers/table.py" --collect "$root/bench/peers/target/criterion" >>"$out/criterion.jsonl"
done

$py "$root/scripts/peers/table.py" "$out/criterion.jsonl" "$out/pinocchio.json" | tee "$out/table.md"
