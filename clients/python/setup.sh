#!/usr/bin/env bash
# Creates clients/python/.venv with the iceoryx2 Python package (requirements.txt). The
# end-to-end test `tests/python_client.rs` uses this interpreter when it exists.
set -euo pipefail
cd "$(dirname "$0")"
python3 -m venv .venv
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
.venv/bin/python -c "import iceoryx2, sixbar_frames; print('iceoryx2 Python package ready:', iceoryx2.__file__)"
