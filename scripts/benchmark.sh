#!/usr/bin/env bash
# The speed measurements quoted in the README (closed loop, gym env, vector env), as JSON.
# Run it on an otherwise idle machine: the numbers are medians of several runs, but a
# second process on a 2-core machine still halves them.
set -euo pipefail
quadtrack bench --json "$@"
