#!/usr/bin/env bash
# The Python package's tests: install it with pip (maturin builds the Rust core) into a fresh
# virtual environment, then pytest, checking against the CLI built from the same tree.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${MUSCLEPAT_VENV:-target/python-venv}"
# The CLI first: maturin's build of the library would make cargo rebuild it for the binary.
# After `cargo test --release` (the README's test command) the binary it built for the CLI
# tests is newer than every source; rebuilding it with the binary's own feature set would
# only recompile the dependencies whose features dev-dependencies widen.
BIN=target/release/musclepat
if [ -x "$BIN" ] && [ -z "$(find src presets python/src Cargo.toml Cargo.lock -newer "$BIN" -print -quit)" ]; then
  echo "python/test.sh: $BIN is newer than the sources; using it"
else
  cargo build --release --bin musclepat
fi
rm -rf "$VENV"
python3 -m venv "$VENV"
"$VENV/bin/pip" install -q --upgrade pip
"$VENV/bin/pip" install -q "./python[test]"
MUSCLEPAT_BIN="$PWD/$BIN" "$VENV/bin/pytest" -q python/tests
