# control-itra: build, demo, tests and install.
#   make demo   - run the main demo on the embedded default model
#   make test   - everything CI runs
PREFIX ?= /usr/local
CARGO ?= cargo
ORT_DIR := third_party/onnxruntime
RELEASE := target/release
CFLAGS_TEST := -std=c11 -Wall -Wextra -Werror -fsanitize=address,undefined -fno-omit-frame-pointer -g -Iinclude
LDFLAGS_CITRA := -L$(RELEASE) -lcitra -Wl,-rpath,$(CURDIR)/$(RELEASE) -lm
BUILD := build

.PHONY: all ort lib demo test test-rust test-c test-python header clean lanelet2-reference bench-instructions
PYENV := $(BUILD)/pyenv
# The quick dataset the Rust, data, training and evaluation tests read through $$CITRA_DATA.
QUICK_DATA := $(BUILD)/dataset-quick
QUICK_LOCATIONS := gen_grid_4x4_1lane_tls gen_roundabout_r18_4arm sumo_cross carla_Town01
# CARLA Town03 as the PyPI lanelet2 package projects it (torchdrivesim's .osm,
# fetched into this cache): the reference of the Rust test
# map::lanelet2::tests::town03_nodes_match_lanelet2, which fails without it.
LANELET2_REF := $(BUILD)/lanelet2-reference

all: lib

ort:
	@./scripts/fetch_onnxruntime.sh

# The release library with ONNX Runtime beside it (found through $ORIGIN).
lib: ort
	$(CARGO) build --release --lib
	@ln -sf $(CURDIR)/$(ORT_DIR)/libonnxruntime.so* $(RELEASE)/

$(BUILD):
	@mkdir -p $(BUILD)

$(BUILD)/minimal: examples_c/minimal.c include/citra.h lib | $(BUILD)
	$(CC) -O2 -Wall -Wextra -Werror -Iinclude $< -o $@ $(LDFLAGS_CITRA)

demo: $(BUILD)/minimal
	./$(BUILD)/minimal $(BUILD)/minimal.png

test: test-rust test-c test-python

# Benches are built, not run (harness = false binaries would run in full).
test-rust: ort $(QUICK_DATA)/manifest.json $(LANELET2_REF)/town03_nodes.json
	CITRA_DATA=$(CURDIR)/$(QUICK_DATA) CITRA_TOWN03_NODES=$(CURDIR)/$(LANELET2_REF)/town03_nodes.json $(CARGO) test
	$(CARGO) build --release --benches

# C examples and C tests under AddressSanitizer + UBSan; the header as C++ too.
test-c: lib | $(BUILD)
	$(CC) $(CFLAGS_TEST) examples_c/minimal.c -o $(BUILD)/minimal_asan $(LDFLAGS_CITRA)
	$(CC) $(CFLAGS_TEST) tests/c/test_api.c -o $(BUILD)/test_api_asan $(LDFLAGS_CITRA)
	$(CC) $(CFLAGS_TEST) examples_c/traffic.c -o $(BUILD)/traffic_asan $(LDFLAGS_CITRA)
	@# A host built against the previous layout (tests/c/old_abi/citra.h, not include/) on today's library.
	$(CC) $(subst -Iinclude,-Itests/c/old_abi,$(CFLAGS_TEST)) tests/c/old_abi/old_host.c -o $(BUILD)/old_host_asan $(LDFLAGS_CITRA)
	$(CXX) -std=c++17 -Wall -Wextra -Werror -Iinclude -x c++ -fsyntax-only include/citra.h
	ASAN_OPTIONS=detect_leaks=1 LSAN_OPTIONS=suppressions=$(CURDIR)/tests/c/lsan.supp ./$(BUILD)/minimal_asan $(BUILD)/minimal_asan.png
	ASAN_OPTIONS=detect_leaks=1 LSAN_OPTIONS=suppressions=$(CURDIR)/tests/c/lsan.supp ./$(BUILD)/test_api_asan $(CURDIR)
	ASAN_OPTIONS=detect_leaks=1 LSAN_OPTIONS=suppressions=$(CURDIR)/tests/c/lsan.supp ./$(BUILD)/old_host_asan $(CURDIR)
	@# Traffic placed and routed by the library on maps of three formats it is not told.
	ASAN_OPTIONS=detect_leaks=1 LSAN_OPTIONS=suppressions=$(CURDIR)/tests/c/lsan.supp ./$(BUILD)/traffic_asan \
	  tests/fixtures/maps/carla_Town01.net.xml --cars 30 --steps 200 --png $(BUILD)/traffic_town01.png
	ASAN_OPTIONS=detect_leaks=1 LSAN_OPTIONS=suppressions=$(CURDIR)/tests/c/lsan.supp ./$(BUILD)/traffic_asan \
	  tests/fixtures/maps/tiny.osm.gz --cars 4 --steps 50 --route 60 --png $(BUILD)/traffic_tiny_osm.png
	ASAN_OPTIONS=detect_leaks=1 LSAN_OPTIONS=suppressions=$(CURDIR)/tests/c/lsan.supp ./$(BUILD)/traffic_asan \
	  tests/fixtures/maps/lanes.json.gz --cars 6 --steps 50 --route 60 --png $(BUILD)/traffic_lanes_json.png
	# Static linking: libcitra.a plus the system libraries Rust needs.
	$(CC) -O2 -Wall -Wextra -Werror -Iinclude tests/c/test_api.c $(RELEASE)/libcitra.a -o $(BUILD)/test_api_static -lpthread -ldl -lm -lgcc_s
	CITRA_ONNXRUNTIME=$(CURDIR)/$(ORT_DIR)/libonnxruntime.so ./$(BUILD)/test_api_static $(CURDIR)

# Python tests (the citra package, data pipeline, training, evaluation) in a
# venv of their own; the package is installed editable, so it uses the
# checkout's target/release/libcitra.so as rebuilt.
$(PYENV)/.installed: onnx/requirements-test.txt python/pyproject.toml python/setup.py | $(BUILD)
	python3 -m venv $(PYENV)
	$(PYENV)/bin/pip install -q -r onnx/requirements-test.txt
	$(PYENV)/bin/pip install -q -e ./python
	touch $@

# The quick dataset (a few SUMO-only locations plus CARLA Town01's net, ~1-2 min)
# that the data, training and evaluation tests read through $$CITRA_DATA.
$(QUICK_DATA)/manifest.json: $(PYENV)/.installed onnx/citra_data/*.py
	rm -rf $(QUICK_DATA)
	PATH=$(CURDIR)/$(PYENV)/bin:$$PATH $(PYENV)/bin/python onnx/scripts/make_dataset.py --quick --procs 2 \
	  --out $(CURDIR)/$(QUICK_DATA) --only $(QUICK_LOCATIONS)

$(LANELET2_REF)/town03_nodes.json: $(PYENV)/.installed scripts/lanelet2_town03_reference.py onnx/citra_eval/towns.py
	$(PYENV)/bin/python scripts/lanelet2_town03_reference.py --out $(CURDIR)/$(LANELET2_REF)

lanelet2-reference: $(LANELET2_REF)/town03_nodes.json

# Every Python test must run here: a skip fails (onnx/tests/conftest.py,
# python/tests/conftest.py).
test-python: $(PYENV)/.installed $(QUICK_DATA)/manifest.json lib
	CITRA_DATA=$(CURDIR)/$(QUICK_DATA) CITRA_TESTS_REQUIRE_ALL=1 $(PYENV)/bin/python -m pytest -q onnx/tests
	CITRA_TESTS_REQUIRE_ALL=1 $(PYENV)/bin/python -m pytest -q python/tests

# Host integration (mk/install.mk) and hardening (mk/hardening.mk) targets.
-include mk/*.mk
# Added here, after the include: prerequisites are read when the rule is parsed.
test: $(INTEGRATION_TESTS) $(HARDENING_TESTS)

header:
	CITRA_UPDATE_HEADER=1 $(CARGO) test --test header

clean:
	rm -rf $(BUILD)
	$(CARGO) clean
