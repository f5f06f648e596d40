#!/usr/bin/env bash
# The project's test command, run by CI (`.ci/run`) and by developers alike.
#
# 1. Installs what the tests need, only when it is missing: glslangValidator (shader
#    compilation), a C++ compiler (the golden tests' FLIP crate), the Vulkan loader, the
#    validation layers, vulkan-tools, Xvfb and the X client libraries (the viewer's window
#    test), and lavapipe from Mesa >= 24.2 (the software Vulkan driver with ray query,
#    ray-tracing pipelines, tessellation, geometry and mesh shaders). On Debian 12 that
#    Mesa comes from bookworm-backports, which is added by deriving the mirror from the
#    machine's own apt sources (no mirror host in this repo).
# 2. Runs `cargo test --workspace`, `cargo xtask codegen --check` (the generated GLSL
#    headers), `cargo xtask shaders --check` and `cargo doc` with warnings as errors.
#
# Usage: ci/test.sh            install missing dependencies, then test
#        ci/test.sh --deps-only install missing dependencies and stop
# Safe to run again: when everything is present it installs nothing and prints one line.
set -euo pipefail

readonly MIN_MESA=24.2
readonly SOURCES_FILE=/etc/apt/sources.list.d/debian.sources
readonly BACKPORTS_FILE=/etc/apt/sources.list.d/caustics-backports.sources

deps_only=false
for arg in "$@"; do
    case "$arg" in
        --deps-only) deps_only=true ;;
        -h|--help) sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "ci/test.sh: unknown argument '$arg' (try --help)" >&2; exit 2 ;;
    esac
done

say() { echo "ci/test.sh: $*"; }
die() { echo "ci/test.sh: error: $*" >&2; exit 1; }

# True when the Debian package $1 is installed.
installed() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q 'install ok installed'; }

# The installed version of Debian package $1, or nothing.
installed_version() { installed "$1" && dpkg-query -W -f='${Version}' "$1"; }

mesa_is_new_enough() {
    local v
    v=$(installed_version mesa-vulkan-drivers) || return 1
    dpkg --compare-versions "$v" ge "$MIN_MESA"
}

# Prints the first URI and the Signed-By keyring of the deb822 stanza in $SOURCES_FILE whose
# Suites field lists exactly $1 (so "bookworm" and not "bookworm-security"), tab-separated.
mirror_for_suite() {
    awk -v want="$1" '
        function flush() {
            if (has && uri != "" && !done) { print uri "\t" key; done = 1 }
            has = 0; uri = ""; key = ""
        }
        /^[[:space:]]*$/ { flush(); next }
        /^[[:space:]]*#/ { next }
        tolower($1) == "uris:" { uri = $2 }
        tolower($1) == "signed-by:" { key = $2 }
        tolower($1) == "suites:" { for (i = 2; i <= NF; i++) if ($i == want) has = 1 }
        END { flush() }
    ' "$SOURCES_FILE"
}

# Runs a command as root: directly when root, through sudo when that exists.
as_root() {
    if [ "$(id -u)" -eq 0 ]; then
        "$@"
    elif command -v sudo >/dev/null 2>&1; then
        sudo "$@"
    else
        die "installing packages needs root, and this is not root and has no sudo; install them by hand: $*"
    fi
}

# Runs a quiet apt command, showing its log only when it fails.
apt_quiet() {
    local log
    log=$(mktemp)
    if ! as_root env DEBIAN_FRONTEND=noninteractive "$@" >"$log" 2>&1; then
        cat "$log" >&2
        rm -f "$log"
        die "'$*' failed (its output is above)"
    fi
    rm -f "$log"
}

install_dependencies() {
    # Without dpkg the packages cannot be checked, let alone installed: require only what the
    # tests cannot run without and leave the Vulkan stack to the developer.
    if ! command -v dpkg-query >/dev/null 2>&1 || ! command -v apt-get >/dev/null 2>&1; then
        command -v glslangValidator >/dev/null 2>&1 || die "glslangValidator is not on PATH and \
this machine has no apt/dpkg, so ci/test.sh cannot install it. Install by hand: glslangValidator \
(glslang), the Vulkan loader, the Khronos validation layers, vulkaninfo (vulkan-tools), and \
Mesa >= $MIN_MESA with lavapipe (its software Vulkan driver)."
        say "no apt/dpkg here: not checking the Vulkan packages; the GPU tests need the Vulkan loader, validation layers and Mesa >= $MIN_MESA lavapipe (or a GPU driver)"
        return
    fi
    local missing=()
    command -v glslangValidator >/dev/null 2>&1 || missing+=(glslang-tools)
    # The golden-image tests' FLIP crate (nv-flip) compiles C++.
    command -v c++ >/dev/null 2>&1 || missing+=(g++)
    local pkg
    # The viewer's window test (crates/caustics-app/tests/view.rs) runs it on a virtual X
    # display (xvfb-run, which needs xauth); winit loads the X client libraries at run time.
    for pkg in libvulkan1 vulkan-validationlayers vulkan-tools xvfb xauth libx11-xcb1 \
        libxcursor1 libxrandr2 libxi6 libxkbcommon-x11-0; do
        installed "$pkg" 2>/dev/null || missing+=("$pkg")
    done
    local need_mesa=false
    mesa_is_new_enough 2>/dev/null || need_mesa=true

    if [ ${#missing[@]} -eq 0 ] && ! $need_mesa; then
        say "test dependencies present (mesa-vulkan-drivers $(installed_version mesa-vulkan-drivers), $(glslangValidator --version 2>/dev/null | head -n1 | sed 's/^Glslang Version: //;s/^/glslang /'))"
        return
    fi

    local wanted="${missing[*]}"
    $need_mesa && wanted="$wanted mesa-vulkan-drivers>=$MIN_MESA"
    say "installing:${wanted} (a few minutes; apt output is shown only on failure)"

    local codename=""
    if [ -r /etc/os-release ]; then
        codename=$(. /etc/os-release && echo "${VERSION_CODENAME:-}")
    fi

    # Mesa: when the configured suites already offer a new enough version (Debian 13 and
    # later), install it from there; on bookworm, add bookworm-backports first.
    local mesa_target=()
    if $need_mesa; then
        apt_quiet apt-get update
        local candidate
        candidate=$(apt-cache policy mesa-vulkan-drivers 2>/dev/null | awk '/Candidate:/ {print $2}')
        if [ -n "$candidate" ] && [ "$candidate" != "(none)" ] \
            && dpkg --compare-versions "$candidate" ge "$MIN_MESA"; then
            :
        elif [ "$codename" = bookworm ]; then
            if [ ! -f "$BACKPORTS_FILE" ]; then
                [ -r "$SOURCES_FILE" ] || die "cannot read $SOURCES_FILE to find the Debian mirror; add bookworm-backports to apt by hand"
                local line uri key
                line=$(mirror_for_suite bookworm)
                [ -n "$line" ] || die "no stanza with 'Suites: bookworm' and a 'URIs:' line in $SOURCES_FILE; add bookworm-backports to apt by hand"
                uri=${line%%$'\t'*}
                key=${line#*$'\t'}
                [ -n "$key" ] || key=/usr/share/keyrings/debian-archive-keyring.gpg
                say "adding bookworm-backports (mirror taken from $SOURCES_FILE) as $BACKPORTS_FILE"
                printf 'Types: deb\nURIs: %s\nSuites: bookworm-backports\nComponents: main\nSigned-By: %s\n' \
                    "$uri" "$key" | as_root tee "$BACKPORTS_FILE" >/dev/null
            fi
            apt_quiet apt-get update
            mesa_target=(-t bookworm-backports)
        else
            die "mesa-vulkan-drivers >= $MIN_MESA is not available from this machine's apt sources (candidate: ${candidate:-none}, release: ${codename:-unknown}); install Mesa >= $MIN_MESA with lavapipe by hand"
        fi
    else
        apt_quiet apt-get update
    fi

    if [ ${#missing[@]} -gt 0 ]; then
        apt_quiet apt-get install -y --no-install-recommends "${missing[@]}"
    fi
    if $need_mesa; then
        apt_quiet apt-get install -y --no-install-recommends "${mesa_target[@]}" mesa-vulkan-drivers
        mesa_is_new_enough || die "mesa-vulkan-drivers is still older than $MIN_MESA after installing ($(installed_version mesa-vulkan-drivers || echo none))"
    fi
    say "installed; mesa-vulkan-drivers $(installed_version mesa-vulkan-drivers)"
}

cd "$(dirname "${BASH_SOURCE[0]}")/.."

install_dependencies
$deps_only && exit 0

command -v cargo >/dev/null 2>&1 || die "cargo is not on PATH; install the Rust toolchain (rustup) first"

# A clean build of the tests writes about 3 GB under target/ (Cargo.toml keeps debug info
# small for that reason); say so up front rather than fail later with a compiler's
# "No space left on device".
mkdir -p target
free_kb=$(df -Pk target | awk 'NR == 2 {print $4}')
if [ -n "$free_kb" ] && [ "$free_kb" -lt $((4 * 1024 * 1024)) ]; then
    say "warning: only $((free_kb / 1024)) MiB free under target/; a clean test build needs about 3 GiB"
fi

cargo test --workspace
cargo xtask codegen --check
cargo xtask shaders --check
# The API docs users read: no broken intra-doc links or stray HTML.
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet
