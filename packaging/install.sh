#!/usr/bin/env bash
# Installs leg and legd with the legd@.service unit:
#   sudo bash packaging/install.sh            then: sudo systemctl enable --now legd@USER
# Builds the release binaries first (skip with --no-build when target/release has them). Puts
#   /usr/local/bin/{leg,legd}, /etc/systemd/system/legd@.service, /etc/leg/legd.env (kept if it
#   exists: it holds this bench's options), /usr/local/share/doc/leg/*.md
# under $DESTDIR if set (for packaging and tests), and reloads systemd when installing for real.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
build=1
for a in "$@"; do
  case "$a" in
    --no-build) build=0 ;;
    *) echo "install.sh: unknown option $a" >&2; exit 2 ;;
  esac
done
root="${DESTDIR:-}"
if [ "$build" = 1 ]; then
  cargo build --release --locked -p leg-daemon --bins
fi
for b in leg legd; do
  [ -x "target/release/$b" ] || { echo "install.sh: target/release/$b missing (build first)" >&2; exit 1; }
done
install -d "$root/usr/local/bin" "$root/etc/systemd/system" "$root/etc/leg" "$root/usr/local/share/doc/leg"
install -m 0755 target/release/leg target/release/legd "$root/usr/local/bin/"
install -m 0644 packaging/legd@.service "$root/etc/systemd/system/legd@.service"
if [ -e "$root/etc/leg/legd.env" ]; then
  echo "install.sh: keeping the existing $root/etc/leg/legd.env" >&2
else
  install -m 0644 packaging/legd.env "$root/etc/leg/legd.env"
fi
install -m 0644 docs/*.md "$root/usr/local/share/doc/leg/"
if [ -z "$root" ] && command -v systemctl >/dev/null 2>&1 && [ -d /run/systemd/system ]; then
  systemctl daemon-reload
fi
echo "installed; enable with: systemctl enable --now legd@USER (options in /etc/leg/legd.env)"
