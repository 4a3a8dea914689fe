#!/usr/bin/env bash
# Builds the binaries that ship to robots and stations, with their debug info split off:
#   deploy/build-binaries.sh [OUT_DIR]        (default: target/ship)
# OUT_DIR gets homeward-agent and homeward-station, stripped, each with a GNU debug link to
# its <name>.debug beside it (line tables and the symbol table: keep it with the release to
# symbolise a crash: gdb follows the link, `gdb -batch -ex 'info line *0x50eb60' homeward-agent`;
# or `llvm-symbolizer --obj=homeward-agent.debug 0x50eb60`). The binaries are the release
# profile's, so what ships is what the benchmarks measured.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-target/ship}"
command -v objcopy >/dev/null || { echo "build-binaries.sh: needs objcopy (binutils)" >&2; exit 2; }
cargo build --release --locked -p homeward-agent -p homeward-station
target="${CARGO_TARGET_DIR:-target}/release"
mkdir -p "$out"
for bin in homeward-agent homeward-station; do
  cp "$target/$bin" "$out/$bin"
  objcopy --only-keep-debug "$out/$bin" "$out/$bin.debug"
  # The link names the file only: it is looked up beside the binary (and in gdb's debug dirs).
  (cd "$out" && objcopy --strip-all --add-gnu-debuglink="$bin.debug" "$bin")
  awk -v b="$bin" -v s="$(stat -c %s "$out/$bin")" -v d="$(stat -c %s "$out/$bin.debug")" \
    'BEGIN { printf "%-18s %6.1f MB   %s.debug %6.1f MB\n", b, s / 1e6, b, d / 1e6 }'
done
