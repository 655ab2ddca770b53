"""The ``ballast-synth`` command installed by the wheel: the same command line as the Rust binary."""

import sys

from . import _native


def main() -> None:
    """Runs ``ballast-synth`` with ``sys.argv`` and exits with its status."""
    sys.exit(_native.run_cli(["ballast-synth", *sys.argv[1:]]))
