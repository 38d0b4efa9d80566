#!/usr/bin/env bash
# Every published crate packages, and its tarball alone type-checks and expands every macro (include_bytes!,
# include_str!, build scripts): a file left out of a tarball fails here.
#
# `cargo package` would verify by building each tarball in debug mode (about 5 min of CI on 2 cores, most of it the
# code generation of the engine at every compiled joint count). This script packages without that build, unpacks
# every tarball into a workspace of its own that patches the crates to each other's unpacked copies, and runs
# `cargo check` there (the libraries and binaries, as `cargo package` builds: a tarball has no path-only
# dev-dependencies, so no tests), starting from the repository's Cargo.lock (offline: the versions it pins).
# Usage: scripts/package_check.sh [work-dir]   (default target/package-check)
set -euo pipefail
cd "$(dirname "$0")/.."
work="${1:-target/package-check}"
rm -rf target/package "$work"
cargo package --workspace --exclude armctl-py --allow-dirty -q --no-verify
mkdir -p "$work/src"
crates=()
for f in target/package/armctl-*.crate; do
  tar -xzf "$f" -C "$work/src"
  crates+=("$(basename "$f" .crate)")
done
{
  echo "[workspace]"
  echo "resolver = \"2\""
  printf 'members = ['
  for c in "${crates[@]}"; do printf '"src/%s", ' "$c"; done
  echo "]"
  echo
  echo "[patch.crates-io]"
  for c in "${crates[@]}"; do
    name="${c%-*}"
    echo "$name = { path = \"src/$c\" }"
  done
} > "$work/Cargo.toml"
cp Cargo.lock "$work/Cargo.lock"
echo "unpacked: ${crates[*]}"
# The unpacked files keep the tarball's times, which can be older than an earlier check's artifacts: armctl's own
# artifacts go, so every crate is checked from these sources (third-party ones stay).
rm -rf target/package-verify/*/.fingerprint/armctl-* target/package-verify/*/deps/*armctl*
cargo check --manifest-path "$work/Cargo.toml" --workspace --offline -q \
  --target-dir target/package-verify
echo "every tarball type-checks on its own (${#crates[@]} crates)"
