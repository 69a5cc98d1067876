#!/usr/bin/env bash
# The C and C++ closed loops of the pp controller (docs/EMBEDDED.md), as CI runs them:
# 1. the static archive of the C ABI (cargo build --release -p prescribed-embedded-c);
# 2. the pp suite with the embedded controller's recorder (Schedule, every 0.1 s), 100 s,
#    exported by `cargo xtask run --export-embedded`;
# 3. the simulator's reference runs from the exported numbers (crates/embedded/tests/
#    reference.rs, which also checks that the export's final weights are that run's);
# 4. pp_loop.c, pp_loop.cpp and the 37-line pp_minimal.c compiled with gcc/g++ against the
#    archive and run. Exits non-zero on the first mismatch.
set -euo pipefail
cd "$(dirname "$0")/../.."
out=target/embedded-ci
mkdir -p "$out"

cargo build --release --quiet -p prescribed-embedded-c
cargo xtask run pp --out "$out" --export-embedded "$out/pp.txt" \
  --set 'controller.buffer.recorder={schedule={period=0.1}}' --set output.figures=false
# An ignored test of prescribed-embedded; `--workspace --release` gives it the features and the
# profile of CI's earlier `cargo test --workspace --release`, so nothing is rebuilt there (tests
# run in their crate: absolute paths). Every crate's `it` binary runs; only embedded's has it.
PP_EMBEDDED_LIST="$PWD/$out/pp.txt" PP_EMBEDDED_REFERENCE="$PWD/$out/reference.txt" \
  cargo test --workspace --release --quiet --test it -- --ignored --nocapture --exact \
  reference::write_the_reference_runs

lib=target/release/libprescribed_embedded.a
inc=(-Icrates/embedded-c/include -Iexamples/c)
libs=(-lm -lpthread -ldl)
gcc -std=c11 -O2 -Wall -Wextra -Werror "${inc[@]}" examples/c/pp_loop.c "$lib" "${libs[@]}" -o "$out/pp_loop"
g++ -std=c++17 -O2 -Wall -Wextra -Werror "${inc[@]}" examples/cpp/pp_loop.cpp "$lib" "${libs[@]}" -o "$out/pp_loop_cpp"
gcc -std=c11 -O2 -Wall -Wextra -Werror "${inc[@]}" examples/c/pp_minimal.c examples/c/fake_robot.c "$lib" "${libs[@]}" \
  -o "$out/pp_minimal"

"$out/pp_loop" "$out/pp.txt" "$out/reference.txt"
"$out/pp_loop_cpp" "$out/pp.txt" "$out/reference.txt"
"$out/pp_minimal" "$out/pp.txt"
echo "examples/c/run.sh: the C and C++ loops agree with the simulator"
