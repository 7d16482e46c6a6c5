#!/usr/bin/env bash
# Mutation testing of the test suites (a tool for people, not a CI step): see scripts/mutate.py and
# tests/README.md, "Mutation testing". Needs python3 (Debian: python3), cmake and a compiler.
set -euo pipefail
exec python3 "$(dirname "$0")/mutate.py" "$@"
