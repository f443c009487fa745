#!/usr/bin/env sh
# Install the TypeScript MCAP reader used by tests/recordings/test_independent_readers.py.
# CI: run `sh tests/recordings/js/install.sh` once before pytest (needs node >= 18 and npm).
set -e
cd "$(dirname "$0")"
npm ci --no-audit --no-fund --ignore-scripts
