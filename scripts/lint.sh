#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Lints the C++ sources the way CI does; exits non-zero on any finding.
#   scripts/lint.sh format             clang-format-14 (.clang-format) over the tracked C++ sources
#                                      and OpenCL kernels: lists the files that differ, changes nothing
#   scripts/lint.sh format --fix       rewrites those files in place instead
#   scripts/lint.sh tidy BUILD_DIR     clang-tidy-14 (.clang-tidy) over host/**/*.cpp with
#                                      BUILD_DIR/compile_commands.json (configure with
#                                      -DCMAKE_EXPORT_COMPILE_COMMANDS=ON, then build the sparkle
#                                      target once so that the generated headers exist)
#   scripts/lint.sh all BUILD_DIR      both
# CLANG_FORMAT, CLANG_TIDY and RUN_CLANG_TIDY name other binaries; JOBS the parallel tidy runs.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

clang_format=${CLANG_FORMAT:-clang-format-14}
clang_tidy=${CLANG_TIDY:-clang-tidy-14}
run_clang_tidy=${RUN_CLANG_TIDY:-run-clang-tidy-14}
jobs=${JOBS:-$(nproc)}

usage() {
    echo "usage: $0 format [--fix] | tidy BUILD_DIR | all BUILD_DIR" >&2
    exit 2
}

need() {
    command -v "$1" > /dev/null || { echo "lint: $1 not found (apt-get install clang-format-14 clang-tidy-14)" >&2; exit 2; }
}

in_git() { git rev-parse --is-inside-work-tree > /dev/null 2>&1; }

# The files clang-format checks: the C++ sources and headers and the OpenCL C kernels. Not the
# kernel headers kernels/*.h (C shared with the host: hand-aligned tables and X-macro lists that
# clang-format re-flows badly) nor the *.hpp.in templates (it splits their @VARIABLE@s).
format_files() {
    if in_git; then
        git ls-files -- '*.cpp' '*.hpp' 'kernels/*.cl'
    else
        { find host tests benchmarks -type f \( -name '*.cpp' -o -name '*.hpp' \); find kernels -type f -name '*.cl'; } | sort
    fi
}

# The files clang-tidy checks: the host code (not tests, benchmarks or the generated sources).
tidy_files() {
    if in_git; then
        git ls-files -- 'host/*.cpp'
    else
        find host -type f -name '*.cpp' | sort
    fi
}

run_format() {
    need "$clang_format"
    local fix=${1:-} differ=() f
    while IFS= read -r f; do
        if [ "$fix" = --fix ]; then
            "$clang_format" -i --style=file "$f"
        elif ! "$clang_format" --dry-run --Werror --style=file "$f" > /dev/null 2>&1; then
            differ+=("$f")
        fi
    done < <(format_files)
    [ "$fix" = --fix ] && return 0
    if [ ${#differ[@]} -gt 0 ]; then
        printf 'lint format: %s differs from .clang-format\n' "${differ[@]}" >&2
        echo "lint format: ${#differ[@]} file(s); see with $clang_format --dry-run FILE, fix with $0 format --fix" >&2
        return 1
    fi
    echo "lint format: clean"
}

run_tidy() {
    local build=${1:-}
    [ -n "$build" ] || usage
    build=$(cd "$build" && pwd)
    [ -f "$build/compile_commands.json" ] || {
        echo "lint tidy: $build/compile_commands.json missing: configure with -DCMAKE_EXPORT_COMPILE_COMMANDS=ON" >&2
        exit 2
    }
    need "$clang_tidy"
    local files=() f
    while IFS= read -r f; do files+=("$root/$f"); done < <(tidy_files)
    for f in "${files[@]}"; do
        grep -qF "\"$f\"" "$build/compile_commands.json" || {
            echo "lint tidy: $f is not in $build/compile_commands.json (reconfigure)" >&2
            exit 2
        }
    done
    if command -v "$run_clang_tidy" > /dev/null; then
        # Its file arguments are regular expressions over the database's entries.
        local patterns=()
        for f in "${files[@]}"; do patterns+=("^$(printf '%s' "$f" | sed 's/[][\.*^$+?(){}|]/\\&/g')\$"); done
        if ! "$run_clang_tidy" -clang-tidy-binary "$(command -v "$clang_tidy")" -p "$build" -j "$jobs" -quiet \
            "${patterns[@]}"; then
            echo "lint tidy: findings (or a file that does not compile) above" >&2
            return 1
        fi
    else
        local failed=0
        for f in "${files[@]}"; do "$clang_tidy" -p "$build" --quiet "$f" || failed=1; done
        [ $failed -eq 0 ] || { echo "lint tidy: findings above" >&2; return 1; }
    fi
    echo "lint tidy: clean"
}

case "${1:-}" in
format)
    [ $# -le 2 ] || usage
    [ $# -eq 1 ] || [ "$2" = --fix ] || usage
    run_format "${2:-}"
    ;;
tidy)
    [ $# -eq 2 ] || usage
    run_tidy "$2"
    ;;
all)
    [ $# -eq 2 ] || usage
    status=0
    run_format || status=1
    run_tidy "$2" || status=1
    exit $status
    ;;
*) usage ;;
esac
