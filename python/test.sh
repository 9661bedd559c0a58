#!/usr/bin/env bash
# The Python package's tests: install it with pip (maturin builds the Rust core) into a fresh
# virtual environment, then pytest, checking against the CLI built from the same tree.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${MUSCLEPAT_VENV:-target/python-venv}"
# The CLI first: maturin's build of the library would make cargo rebuild it for the binary.
cargo build --release --bin musclepat
rm -rf "$VENV"
python3 -m venv "$VENV"
"$VENV/bin/pip" install -q --upgrade pip
"$VENV/bin/pip" install -q "./python[test]"
MUSCLEPAT_BIN="$PWD/target/release/musclepat" "$VENV/bin/pytest" -q python/tests
