#!/usr/bin/env bash
# Sets up forewarn as a service: the dedicated user, the binary, the configuration and the
# systemd unit (docs/deploy.md).
#
#   sudo deploy/setup-user.sh [--binary target/release/forewarn] [--config config/forewarn.toml]
#                             [--user forewarn] [--realtime] [--root DIR] [--no-start]
#
# * creates the system user and group (no login shell, no home) if they do not exist;
# * installs the binary as /usr/local/bin/forewarn, the configuration as
#   /etc/forewarn/forewarn.toml (root:GROUP 0640; an existing one is kept), the unit as
#   /etc/systemd/system/forewarn.service (and with --realtime the SCHED_FIFO drop-in);
# * checks the configuration as that user (`forewarn run --check-config`);
# * reloads systemd and enables and starts the service, unless --no-start or --root.
# --root DIR installs into DIR instead of / (a staging tree for a package or an image): no user is
# created there, systemd is not touched, and the check runs as the calling user.
# Run it again after an upgrade: it replaces binary and unit, keeps the configuration.
set -euo pipefail

here="$(cd "$(dirname "$0")" && pwd)"
binary="$here/../target/release/forewarn"
config="$here/../config/forewarn.toml"
user="forewarn"
realtime=0
root=""
start=1

die() {
    echo "setup-user.sh: $*" >&2
    exit 1
}

while [ $# -gt 0 ]; do
    case "$1" in
    --binary) binary="${2:?--binary needs a path}"; shift 2 ;;
    --config) config="${2:?--config needs a path}"; shift 2 ;;
    --user) user="${2:?--user needs a name}"; shift 2 ;;
    --realtime) realtime=1; shift ;;
    --root) root="${2:?--root needs a directory}"; shift 2 ;;
    --no-start) start=0; shift ;;
    -h | --help) sed -n '2,17p' "$0"; exit 0 ;;
    *) die "unknown argument '$1' (see --help)" ;;
    esac
done

[ -x "$binary" ] || die "no executable forewarn at $binary (cargo build --release, or --binary PATH)"
[ -f "$config" ] || die "no configuration at $config (--config PATH)"
[[ "$user" =~ ^[a-z_][a-z0-9_-]*$ ]] || die "'$user' is not a valid user name"
if [ -z "$root" ]; then
    [ "$(id -u)" -eq 0 ] || die "run as root (or with --root DIR for a staging tree)"
else
    mkdir -p "$root"
    root="$(cd "$root" && pwd)"
fi

if [ -z "$root" ]; then
    if ! getent group "$user" >/dev/null; then
        groupadd --system "$user"
    fi
    if ! getent passwd "$user" >/dev/null; then
        useradd --system --gid "$user" --no-create-home --home-dir /nonexistent --shell /usr/sbin/nologin \
            --comment "forewarn safety sidecar" "$user"
        echo "created system user $user"
    fi
    group="$user"
else
    group="$(id -gn)"
fi

install -d -m 0755 "$root/usr/local/bin" "$root/etc/systemd/system"
install -m 0755 "$binary" "$root/usr/local/bin/forewarn"
install -d -m 0750 -o "$(id -u)" -g "$group" "$root/etc/forewarn"
if [ -e "$root/etc/forewarn/forewarn.toml" ]; then
    echo "kept the existing $root/etc/forewarn/forewarn.toml"
else
    install -m 0640 -o "$(id -u)" -g "$group" "$config" "$root/etc/forewarn/forewarn.toml"
fi
unit="$root/etc/systemd/system/forewarn.service"
sed -e "s/^User=forewarn$/User=$user/" -e "s/^Group=forewarn$/Group=$user/" "$here/forewarn.service" >"$unit"
chmod 0644 "$unit"
if [ "$realtime" -eq 1 ]; then
    install -d -m 0755 "$unit.d"
    install -m 0644 "$here/forewarn.service.d/realtime.conf" "$unit.d/realtime.conf"
elif [ -e "$unit.d/realtime.conf" ]; then
    echo "note: $unit.d/realtime.conf from an earlier --realtime is still there"
fi

# The configuration, model and robot as the service will load them.
check=("$root/usr/local/bin/forewarn" run --config "$root/etc/forewarn/forewarn.toml" --check-config)
workdir="$root/var/lib/forewarn"
install -d -m 0750 "$workdir"
if [ -z "$root" ]; then
    chown "$user:$group" "$workdir"
    (cd "$workdir" && runuser -u "$user" -- "${check[@]}") || die "the configuration does not check as user $user"
else
    (cd "$workdir" && "${check[@]}") || die "the configuration does not check"
fi

if [ -n "$(command -v sysctl)" ]; then
    scope="$(sysctl -n kernel.yama.ptrace_scope 2>/dev/null || echo unknown)"
    if [ "$scope" = "0" ]; then
        echo "warning: kernel.yama.ptrace_scope is 0: any process of user $user can attach to the sidecar (docs/threat-model.md)"
    fi
fi

# iceoryx2 keeps its records under /tmp/iceoryx2, made (0750) by the first user that runs it: a
# directory of another user there (root running a test, say) locks the service out.
if [ -z "$root" ] && [ -d /tmp/iceoryx2 ]; then
    owner="$(stat -c %U /tmp/iceoryx2)"
    if [ "$owner" != "$user" ]; then
        echo "warning: /tmp/iceoryx2 belongs to $owner, not $user: the sidecar cannot open its services." >&2
        echo "         With every iceoryx2 process stopped: rm -rf /tmp/iceoryx2 /dev/shm/iox2_* (docs/deploy.md)" >&2
    fi
fi

if [ -z "$root" ] && [ "$start" -eq 1 ]; then
    if [ -d /run/systemd/system ]; then
        systemctl daemon-reload
        systemctl enable --now forewarn.service
        systemctl --no-pager --lines=5 status forewarn.service || true
    else
        echo "systemd is not running here: start it with 'systemctl enable --now forewarn' on the target"
    fi
fi
echo "installed under ${root:-/}: the tracker's publisher and the robot's control loop must run as user $user"
