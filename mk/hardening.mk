# Hardening (docs/hardening.md): valgrind memcheck of the C example and the
# C API test, fuzzing smoke runs, and the soak.
#   make test-valgrind   - memcheck, zero errors and zero definitely-lost bytes (~3 min)
#   make fuzz-smoke      - every fuzz target for FUZZ_TIME s (default 20), one at a time
#   make soak-quick      - 2,000 steps of the 100-agent soak (release)
#   make soak            - the full 100,000-step soak (~20 min of CPU)
# `make test` runs $(HARDENING_TESTS) once the lead adds it there.

.PHONY: test-valgrind fuzz-build fuzz-smoke soak-quick soak bench-instructions

HARDENING_TESTS := test-valgrind

VALGRIND ?= valgrind
VALGRIND_FLAGS := --error-exitcode=1 --leak-check=full --errors-for-leak-kinds=definite \
	--suppressions=$(CURDIR)/tests/c/valgrind.supp --num-callers=30
# Plain builds (no ASan: valgrind and ASan do not mix), with debug info.
CFLAGS_VG := -std=c11 -O1 -g -Wall -Wextra -Werror -Iinclude

$(BUILD)/minimal_vg: examples_c/minimal.c include/citra.h lib | $(BUILD)
	$(CC) $(CFLAGS_VG) $< -o $@ $(LDFLAGS_CITRA)

$(BUILD)/test_api_vg: tests/c/test_api.c include/citra.h lib | $(BUILD)
	$(CC) $(CFLAGS_VG) $< -o $@ $(LDFLAGS_CITRA)

test-valgrind: $(BUILD)/minimal_vg $(BUILD)/test_api_vg
	@command -v $(VALGRIND) >/dev/null || { echo "valgrind not found (apt-get install valgrind)"; exit 1; }
	$(VALGRIND) $(VALGRIND_FLAGS) ./$(BUILD)/minimal_vg $(BUILD)/minimal_vg.png
	$(VALGRIND) $(VALGRIND_FLAGS) ./$(BUILD)/test_api_vg $(CURDIR)

# cargo-fuzz needs nightly flags; RUSTC_BOOTSTRAP=1 lets stable use them.
FUZZ_TARGETS := lanelet2 sumo json_map model_spec capi_sequence gz light_programs lanes
FUZZ_TIME ?= 20
FUZZ_FLAGS ?= -rss_limit_mb=2048 -timeout=10 -max_len=16384
FUZZ_ENV := RUSTC_BOOTSTRAP=1 CITRA_ONNXRUNTIME=$(CURDIR)/$(ORT_DIR)/libonnxruntime.so

fuzz-build: ort
	@$(CARGO) fuzz --version >/dev/null 2>&1 || { echo "cargo-fuzz not found: cargo install cargo-fuzz"; exit 1; }
	cd fuzz && $(FUZZ_ENV) $(CARGO) fuzz build -a

# New inputs go to fuzz/corpus/<target> (git-ignored); the committed seeds
# in tests/fixtures/fuzz/<target> are read only. Crashes land in fuzz/artifacts/.
fuzz-smoke: fuzz-build
	@for t in $(FUZZ_TARGETS); do \
		mkdir -p fuzz/corpus/$$t; \
		echo "== fuzz $$t for $(FUZZ_TIME) s"; \
		(cd fuzz && $(FUZZ_ENV) $(CARGO) fuzz run -a $$t corpus/$$t ../tests/fixtures/fuzz/$$t -- \
			-max_total_time=$(FUZZ_TIME) $(FUZZ_FLAGS)) || exit 1; \
	done

soak-quick: ort
	$(CARGO) test --release --bench soak -- --ignored soak_quick --nocapture

soak: ort | $(BUILD)
	CITRA_SOAK_LOG=$(CURDIR)/$(BUILD)/soak.log $(CARGO) test --release --bench soak -- --ignored soak_full --nocapture

# Instruction counts per view, model call and agent-step (issue 15; callgrind,
# load-proof): the README's Speed figures come from this.
BENCH_MAP ?= $(firstword $(wildcard onnx/datasets/v2/maps/carla_Town03.net.xml))
bench-instructions: ort
	$(CARGO) build --release --bench instructions
	scripts/bench_instructions.sh $(BENCH_MAP) 100
