#!/usr/bin/env bash
# scripts/check-deps passes on the tree and catches an include that crosses the architecture.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
scratch=$(mktemp -d); trap 'rm -rf "$scratch"' EXIT

expect_rc 0 "the source tree has no forbidden includes" -- python3 "$src/scripts/check-deps" --root "$src"
mkdir -p "$scratch/docs" "$scratch/src/telemesh/core" "$scratch/src/telemesh/io"
cp "$src/docs/ARCHITECTURE.md" "$scratch/docs/"
printf '#include "telemesh/core/image.hpp"\n' > "$scratch/src/telemesh/io/ok.cpp"
printf '#include <vector>\n#include "telemesh/io/file.hpp"\n' > "$scratch/src/telemesh/core/bad.hpp"
expect_rc 1 "core including io is refused" -- python3 "$src/scripts/check-deps" --root "$scratch"
expect_contains "src/telemesh/core/bad.hpp:2: core includes telemesh/io/, but core may depend only on: nothing" "the error names file, line and rule"
mkdir -p "$scratch/src/telemesh/mystery"
rm "$scratch/src/telemesh/core/bad.hpp"
expect_rc 1 "a stage missing from the table is refused" -- python3 "$src/scripts/check-deps" --root "$scratch"
expect_contains "stage mystery is not in the table" "and named"
finish
