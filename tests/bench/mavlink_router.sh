#!/usr/bin/env bash
# Build mavlink-router (https://github.com/mavlink-router/mavlink-router) as a
# peer for tests/bench/router_bench.py and tests/bench/router_callgrind.py.
# Nothing of it is committed: the sources and the build stay outside the
# repository, and the script prints the path of the binary it built.
#
#   tests/bench/mavlink_router.sh ROUTER_SRC C_LIBRARY_V2 [BUILD_DIR]
#
# or with MAVLINK_ROUTER_SRC, MAVLINK_C_LIBRARY_V2 and MAVLINK_ROUTER_BUILD in
# the environment. BUILD_DIR defaults to /tmp/mavlink-router-build and must
# not be inside this repository.
#
# ROUTER_SRC is either a work tree of mavlink-router or its git directory (a
# bare clone); C_LIBRARY_V2 the same for https://github.com/mavlink/c_library_v2,
# mavlink-router's submodule modules/mavlink_c_library_v2 (the generated
# MAVLink C headers; meson.build includes its ardupilotmega/ directory). Get
# them with
#
#   git clone --bare https://github.com/mavlink-router/mavlink-router
#   git clone --bare https://github.com/mavlink/c_library_v2
#
# (or `git clone --recursive` of mavlink-router, which fills the submodule:
# then pass the clone and its own modules/mavlink_c_library_v2).
# From git directories the script exports mavlink-router's HEAD and, of the
# headers, the very commit that mavlink-router's tree records for its
# submodule (c_library_v2 HEAD if that commit is missing), into
# BUILD_DIR/src; from a work tree of c_library_v2 it copies it as it is.
#
# Needs: apt-get install -y meson ninja-build pkg-config g++ (and git for git
# directories). The build type is meson's debugoptimized, mavlink-router's
# default (-O2 -g: symbols for callgrind), with systemd's unit directory
# pointed into the build directory (no systemd needed).
set -euo pipefail

src_in=${1:-${MAVLINK_ROUTER_SRC:-}}
lib_in=${2:-${MAVLINK_C_LIBRARY_V2:-}}
build=${3:-${MAVLINK_ROUTER_BUILD:-/tmp/mavlink-router-build}}
if [[ -z $src_in || -z $lib_in ]]; then
    sed -n '2,31p' "$0" | sed 's/^# \{0,1\}//' >&2
    exit 2
fi
repo=$(cd "$(dirname "$0")/../.." && pwd -P)
build=$(realpath -m "$build")
case "$build/" in
    "$repo"/*) echo "BUILD_DIR $build is inside the repository $repo: choose one outside" >&2; exit 2 ;;
esac
mkdir -p "$build"
for tool in meson ninja pkg-config g++; do
    command -v "$tool" >/dev/null || { echo "$tool missing: apt-get install -y meson ninja-build pkg-config g++" >&2; exit 2; }
done

is_git_dir() { [[ -f $1/HEAD && -d $1/objects ]]; }

src=$build/src
sub_commit=
if is_git_dir "$src_in"; then
    head=$(git --git-dir="$src_in" rev-parse HEAD)
    sub_commit=$(git --git-dir="$src_in" ls-tree HEAD modules/mavlink_c_library_v2 | awk '{print $3}')
    # Export again only when the commit changed (a fresh export rebuilds everything).
    if [[ $(cat "$src/.exported" 2>/dev/null) != "$head" ]]; then
        rm -rf "$src"
        mkdir -p "$src"
        git --git-dir="$src_in" archive HEAD | tar -x -C "$src"
        echo "$head" >"$src/.exported"
        echo "mavlink-router ${head:0:10} exported to $src" >&2
    fi
else
    [[ -f $src_in/meson.build && -f $src_in/src/mainloop.cpp ]] || { echo "$src_in: not mavlink-router's source" >&2; exit 2; }
    src=$(cd "$src_in" && pwd -P)
fi

lib=$src/modules/mavlink_c_library_v2
if is_git_dir "$lib_in"; then
    commit=$sub_commit
    if [[ -z $commit ]] || ! git --git-dir="$lib_in" cat-file -e "$commit^{commit}" 2>/dev/null; then
        [[ -n $commit ]] && echo "submodule commit $commit not in $lib_in: using its HEAD" >&2
        commit=HEAD
    fi
    full=$(git --git-dir="$lib_in" rev-parse "$commit^{commit}")
    if [[ $(cat "$lib/.exported" 2>/dev/null) != "$full" ]]; then
        rm -rf "$lib"
        mkdir -p "$lib"
        git --git-dir="$lib_in" archive "$full" | tar -x -C "$lib"
        echo "$full" >"$lib/.exported"
        echo "c_library_v2 ${full:0:10} exported to $lib" >&2
    fi
else
    lib_in=$(cd "$lib_in" && pwd -P)
    if [[ $lib_in != "$lib" ]]; then
        rm -rf "$lib"
        mkdir -p "$(dirname "$lib")"
        cp -a "$lib_in" "$lib"
    fi
fi
[[ -f $lib/ardupilotmega/mavlink.h ]] || { echo "$lib has no ardupilotmega/mavlink.h: not c_library_v2" >&2; exit 2; }

out=$build/build
if [[ ! -f $out/build.ninja ]]; then
    meson setup "$out" "$src" --buildtype=debugoptimized \
        -Dsystemdsystemunitdir="$build/systemd" >&2
fi
nice ninja -C "$out" src/mavlink-routerd >&2
bin=$out/src/mavlink-routerd
"$bin" --version >&2
echo "$bin"
