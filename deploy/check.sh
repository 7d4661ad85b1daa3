#!/usr/bin/env bash
# Checks deploy/ without touching the machine: shellcheck on the scripts (when installed),
# setup-user.sh into a staging root with a built binary (which runs the config check), its refusal
# of a bad configuration, the unit's restart and real-time keys, and `systemd-analyze verify` of
# the staged unit with its SCHED_FIFO drop-in (when systemd-analyze is installed).
# FOREWARN_BIN: the binary to install (default target/debug/forewarn).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="${FOREWARN_BIN:-target/debug/forewarn}"
[ -x "$BIN" ] || { echo "no forewarn binary at $BIN"; exit 1; }
STAGE="$(mktemp -d)"
trap 'rm -rf "$STAGE"' EXIT
passed=0
failed=0
skipped=0
ok() { echo "ok: $1"; passed=$((passed + 1)); }
bad() { echo "FAILED: $1"; failed=$((failed + 1)); }
skip() { echo "skipped: $1"; skipped=$((skipped + 1)); }

if command -v shellcheck >/dev/null; then
    if shellcheck deploy/setup-user.sh deploy/check.sh deploy/measure-rt.sh ci/python-peer.sh; then ok "shellcheck"; else bad "shellcheck"; fi
else
    skip "shellcheck (not installed: apt-get install shellcheck)"
fi

root="$STAGE/root"
if bash deploy/setup-user.sh --binary "$BIN" --root "$root" --realtime >"$STAGE/setup.log" 2>&1; then
    modes="$(cd "$root" && stat -c '%a %n' usr/local/bin/forewarn etc/forewarn etc/forewarn/forewarn.toml \
        etc/systemd/system/forewarn.service etc/systemd/system/forewarn.service.d/realtime.conf)"
    want="755 usr/local/bin/forewarn
750 etc/forewarn
640 etc/forewarn/forewarn.toml
644 etc/systemd/system/forewarn.service
644 etc/systemd/system/forewarn.service.d/realtime.conf"
    if [ "$modes" = "$want" ] && grep -q "configuration OK" "$STAGE/setup.log"; then
        ok "setup-user.sh --root: binary, config (checked), unit and drop-in installed with their modes"
    else
        bad "setup-user.sh --root: files or modes: $modes"
        cat "$STAGE/setup.log"
    fi
else
    bad "setup-user.sh --root"
    cat "$STAGE/setup.log"
fi

echo "no_such_key = 1" >"$STAGE/bad.toml"
if bash deploy/setup-user.sh --binary "$BIN" --root "$STAGE/bad-root" --config "$STAGE/bad.toml" >"$STAGE/bad.log" 2>&1; then
    bad "setup-user.sh accepted a configuration with an unknown key"
elif grep -q "no_such_key" "$STAGE/bad.log" && grep -q "does not check" "$STAGE/bad.log"; then
    ok "setup-user.sh refuses a bad configuration, naming the key"
else
    bad "setup-user.sh's refusal does not name the key"
    cat "$STAGE/bad.log"
fi

unit="$root/etc/systemd/system/forewarn.service"
keys_ok=1
for key in "User=forewarn" "Group=forewarn" "Restart=on-failure" "RestartPreventExitStatus=2" "StartLimitBurst=5" \
    "CPUAffinity=1" "PrivateTmp=no" "ExecStartPre=/usr/local/bin/forewarn run --config /etc/forewarn/forewarn.toml --check-config"; do
    grep -qxF "$key" "$unit" || { echo "  missing in the unit: $key"; keys_ok=0; }
done
grep -qxF "CPUSchedulingPolicy=fifo" "$unit.d/realtime.conf" || { echo "  missing in the drop-in: CPUSchedulingPolicy=fifo"; keys_ok=0; }
if [ "$keys_ok" -eq 1 ]; then ok "the unit's user, restart, affinity and FIFO keys"; else bad "the unit's keys"; fi

if command -v systemd-analyze >/dev/null; then
    # The staged unit with its paths pointing into the staging root (verify checks that they exist).
    mkdir -p "$STAGE/verify/forewarn.service.d"
    sed -e "s|/usr/local/bin/forewarn|$root/usr/local/bin/forewarn|g" "$unit" >"$STAGE/verify/forewarn.service"
    cp "$unit.d/realtime.conf" "$STAGE/verify/forewarn.service.d/"
    if out="$(systemd-analyze verify "$STAGE/verify/forewarn.service" 2>&1)" && [ -z "$out" ]; then
        ok "systemd-analyze verify: the unit and its drop-in"
    else
        bad "systemd-analyze verify: $out"
    fi
else
    skip "systemd-analyze verify (systemd not installed)"
fi

echo "$passed passed, $failed failed, $skipped skipped"
[ "$failed" -eq 0 ]
