#!/usr/bin/env bash
# Installs what the test suite needs, idempotently: Debian packages (socat, systemd) and a Python venv with the
# pinned peers of tests/python/requirements.txt. Fast when everything is already present.
# Prints the venv's python path as its last line.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
req="$here/tests/python/requirements.txt"
venv="${LEG_VENV:-$HOME/.cache/leg/venv}"
stamp="$venv/.requirements.sha256"
want="$(sha256sum "$req" | cut -d' ' -f1)"

# Debian packages: socat (pseudo-terminal peers), systemd (systemd-analyze verifies the service unit).
missing=()
command -v socat >/dev/null 2>&1 || missing+=(socat)
command -v systemd-analyze >/dev/null 2>&1 || missing+=(systemd)
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing Debian packages ${missing[*]}" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >&2 || true
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >&2
fi

if [ ! -x "$venv/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "setup: creating Python venv $venv" >&2
  rm -rf "$venv"
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check --upgrade pip >&2
  "$venv/bin/python" -m pip install -q --disable-pip-version-check -r "$req" >&2
  echo "$want" > "$stamp"
fi
# Fail loudly if a peer cannot be imported: tests that need it must not silently skip.
"$venv/bin/python" -c "import numpy, mujoco, pinocchio, canopen, can, serial, mcap, mcap_protobuf, google.protobuf, iceoryx2, websockets, foxglove_schemas_protobuf" >&2
echo "$venv/bin/python"
