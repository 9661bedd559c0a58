import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def cli():
    """Run the Rust CLI (MUSCLEPAT_BIN, or the repository's release build)."""
    binary = pathlib.Path(os.environ.get("MUSCLEPAT_BIN", ROOT / "target" / "release" / "musclepat"))
    if not binary.exists():
        pytest.fail(f"{binary}: no musclepat binary; run `cargo build --release` or set MUSCLEPAT_BIN")

    def run(*args):
        done = subprocess.run([str(binary), *map(str, args)], capture_output=True, text=True)
        assert done.returncode == 0, f"musclepat {' '.join(map(str, args))}: {done.stderr}"
        return done.stdout

    return run
