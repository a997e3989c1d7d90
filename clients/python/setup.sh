#!/usr/bin/env bash
# Creates a venv with the iceoryx2 Python package (requirements.txt): clients/python/.venv by
# default, or the directory given as the first argument. The end-to-end test
# `tests/python_client.rs` uses clients/python/.venv/bin/python when it exists, else
# $SIXBAR_PYTHON (point it at `<dir>/bin/python` for a venv elsewhere).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="${1:-$here/.venv}"
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$here/requirements.txt"
(cd "$here" && "$venv/bin/python" -c "import iceoryx2, sixbar_frames; print('iceoryx2 Python package ready:', iceoryx2.__file__)")
echo "interpreter: $venv/bin/python"
