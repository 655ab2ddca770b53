#!/usr/bin/env bash
# The Python package (issue 15): builds the wheel with maturin, installs it into a fresh venv
# (numpy only: its metadata, dependencies and the `ballast-synth` command) and into the cached
# venv with torch, then runs tests/python/package (pytest) and type-checks the examples against
# the package's stubs (mypy). Run from .ci/run; works the same by hand.
set -euo pipefail
cd "$(dirname "$0")/../.."
py=${PYTHON:-python3}
venv=target/py/venv
req=tests/python-package-requirements.txt

# torch with its CUDA wheels is ~5.7 GB: the venv is kept while the requirements are unchanged.
if [ ! -x "$venv/bin/python" ] || ! cmp -s "$req" "$venv/.requirements"; then
  rm -rf "$venv"
  "$py" -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r "$req"
  cp "$req" "$venv/.requirements"
fi

# The dev profile reuses what `cargo test --workspace` built (dependencies fully optimised).
rm -rf target/py/wheels
"$venv/bin/maturin" build --quiet --profile dev --strip --interpreter "$venv/bin/python" --out target/py/wheels
wheel=$(ls target/py/wheels/ballast_synth-*-abi3-*.whl)
echo "built $wheel"

fresh=target/py/fresh
rm -rf "$fresh"
"$py" -m venv "$fresh"
"$fresh/bin/pip" install --quiet --disable-pip-version-check "$wheel"
"$fresh/bin/ballast-synth" --version
"$fresh/bin/python" -c "import ballast_synth as b; assert b.gradation('fi23')['name']"

# `pip install .` from the source tree (maturin's PEP 517 backend; the dev profile again, so the
# build above is reused) gives the same package and command.
src=target/py/fresh-src
rm -rf "$src"
"$py" -m venv "$src"
MATURIN_PEP517_ARGS="--profile dev" "$src/bin/pip" install --quiet --disable-pip-version-check .
"$src/bin/ballast-synth" --version
"$src/bin/python" -c "import ballast_synth as b, sys; assert b.gradation('fi23')['name']; assert b.__version__ == sys.argv[1].split()[-1], (b.__version__, sys.argv[1])" "$("$fresh/bin/ballast-synth" --version)"

"$venv/bin/pip" install --quiet --disable-pip-version-check --force-reinstall --no-deps "$wheel"
# The binary `cargo test --workspace` built: `--workspace` resolves features as that build did
# (`-p ballast-synth` would not, and would rebuild most of the tree).
cargo build --quiet --workspace --bins
BALLAST_CLI="$PWD/target/debug/ballast-synth" "$venv/bin/python" -m pytest -q -p no:cacheprovider \
  --basetemp=target/py/pytest tests/python/package

# The examples against the installed package (its .pyi stubs and py.typed), then the package's
# own sources; settings in pyproject.toml ([tool.mypy], strict).
"$venv/bin/mypy" --cache-dir target/py/mypy-cache experiments/table3/train.py crates/python/examples/quickstart.py
"$venv/bin/mypy" --cache-dir target/py/mypy-cache crates/python/python/ballast_synth
# The stubs against the installed native module: a function added to one and not the other
# fails here.
"$venv/bin/python" -m mypy.stubtest --mypy-config-file pyproject.toml ballast_synth
