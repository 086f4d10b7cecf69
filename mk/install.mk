# Host integration (issue 6): install, packaging tests, SUMO co-simulation,
# game-loop example. Included by the Makefile (-include mk/*.mk); uses its
# PREFIX, BUILD, RELEASE, ORT_DIR, PYENV, LDFLAGS_CITRA and `lib` target.
#
#   make install [PREFIX=/usr/local] [DESTDIR=]  library, headers, pkg-config, CMake package, ONNX Runtime
#   make uninstall [PREFIX=...]
#   make test-install    install into build/prefix; build + run C and C++ consumers (pkg-config, CMake)
#   make test-sumo       frame-conversion test + SUMO co-simulation on tests/sumo's grid
#   make test-sumo-component  the citra_sumo component (libsumo and libtraci) on the grid, an
#                        unsignalised net, hand-back, reroutes and stops, selection, step lengths
#   make sumo-component  libcitra_sumo.so (libsumo) and libcitra_sumo_traci.so (libtraci) in build/integ
#   make install-sumo [PREFIX=...]  the component, its header, pkg-config file and CMake package
#   make test-game-loop  10 Hz model inside a 60 FPS render loop, PNG frames in build/game_loop/
#   make sumo-city       the long co-simulation on SUMO's Braunschweig net (not part of the tests)
#
# cmake (and pkg-config, if the system lacks it) come from PyPI into
# build/pyenv, so a fresh machine needs no root and no apt-get.

INTEGRATION_TESTS := test-install test-sumo test-sumo-component test-game-loop

.PHONY: install uninstall test-install test-sumo test-game-loop sumo-city sumo-component install-sumo $(INTEGRATION_TESTS)

DESTDIR ?=
CITRA_VERSION := $(shell sed -n 's/^version *= *"\([^"]*\)".*/\1/p' Cargo.toml | head -n 1)
INTEG := $(BUILD)/integ
TEST_PREFIX := $(CURDIR)/$(BUILD)/prefix
CMAKE_PIN := cmake==4.4.4
PKGCONF_PIN := pkgconf==3.0.7.post0
# SUMO from the eclipse-sumo wheel in build/pyenv (evaluated in recipes, after the venv exists).
# Another SUMO: make ... SUMO_DIR=/its/SUMO_HOME SUMO_INC=/its/include SUMO_LIB=/its/lib
# (SUMO_INC holds libsumo/libsumo.h, SUMO_LIB libsumocpp.so and libtracicpp.so).
SUMO_DIR = $$($(CURDIR)/$(PYENV)/bin/python -c 'import sumo, os; print(os.path.dirname(sumo.__file__))')
SUMO_INC = $(SUMO_DIR)/include
SUMO_LIB = $(SUMO_DIR)/lib64
SUMO_ENV = SUMO_HOME=$(SUMO_DIR) PROJ_DATA=$(SUMO_DIR)/data/proj

# install_tree(root, prefix): root is where files go ($(DESTDIR)$(PREFIX)),
# prefix what the pkg-config file names.
define install_tree
	install -d $(1)/lib/pkgconfig $(1)/lib/cmake/citra $(1)/include
	install -m 755 $(RELEASE)/libcitra.so $(1)/lib/libcitra.so
	install -m 644 $(RELEASE)/libcitra.a $(1)/lib/libcitra.a
	@# ONNX Runtime beside libcitra.so, which looks in its own folder ($$ORIGIN).
	v=$$(cat $(ORT_DIR)/VERSION) && \
	  install -m 755 $(ORT_DIR)/libonnxruntime.so.$$v $(1)/lib/libonnxruntime.so.$$v && \
	  ln -sfn libonnxruntime.so.$$v $(1)/lib/libonnxruntime.so.1 && \
	  ln -sfn libonnxruntime.so.$$v $(1)/lib/libonnxruntime.so
	install -m 644 include/citra.h include/citra.hpp $(1)/include/
	sed -e 's|@PREFIX@|$(2)|g' -e 's|@VERSION@|$(CITRA_VERSION)|g' packaging/citra.pc.in > $(1)/lib/pkgconfig/citra.pc
	sed -e 's|@VERSION@|$(CITRA_VERSION)|g' packaging/citraConfig.cmake.in > $(1)/lib/cmake/citra/citraConfig.cmake
	sed -e 's|@VERSION@|$(CITRA_VERSION)|g' packaging/citraConfigVersion.cmake.in > $(1)/lib/cmake/citra/citraConfigVersion.cmake
	@echo "installed control-itra $(CITRA_VERSION) into $(1)"
endef

install: lib
	$(call install_tree,$(DESTDIR)$(PREFIX),$(PREFIX))

uninstall:
	rm -f $(DESTDIR)$(PREFIX)/lib/libcitra.so $(DESTDIR)$(PREFIX)/lib/libcitra.a \
	  $(DESTDIR)$(PREFIX)/lib/libonnxruntime.so* $(DESTDIR)$(PREFIX)/include/citra.h \
	  $(DESTDIR)$(PREFIX)/include/citra.hpp $(DESTDIR)$(PREFIX)/lib/pkgconfig/citra.pc
	rm -rf $(DESTDIR)$(PREFIX)/lib/cmake/citra
	rm -f $(DESTDIR)$(PREFIX)/lib/libcitra_sumo.so $(DESTDIR)$(PREFIX)/lib/libcitra_sumo_traci.so \
	  $(DESTDIR)$(PREFIX)/include/citra_sumo.hpp $(DESTDIR)$(PREFIX)/lib/pkgconfig/citra_sumo*.pc
	rm -rf $(DESTDIR)$(PREFIX)/lib/cmake/citra_sumo

$(INTEG):
	@mkdir -p $(INTEG)

# Build tools for the consumer tests: the system's, else PyPI's in build/pyenv.
$(PYENV)/.integration-tools: $(PYENV)/.installed
	@command -v cmake >/dev/null || $(PYENV)/bin/pip install -q $(CMAKE_PIN)
	@command -v pkg-config >/dev/null || $(PYENV)/bin/pip install -q $(PKGCONF_PIN)
	touch $@
CMAKE_BIN = $$(command -v cmake || echo $(CURDIR)/$(PYENV)/bin/cmake)
PKG_CONFIG_BIN = $$(command -v pkg-config || echo $(CURDIR)/$(PYENV)/bin/pkgconf)

# Out-of-tree consumers against the installed tree, with no help from the
# build tree: ONNX Runtime must come from build/prefix/lib (checked by the
# programs), so CITRA_ONNXRUNTIME and ORT_DYLIB_PATH are unset.
test-install: lib $(PYENV)/.integration-tools | $(INTEG)
	rm -rf $(TEST_PREFIX) $(INTEG)/consumers $(INTEG)/pc
	$(call install_tree,$(TEST_PREFIX),$(TEST_PREFIX))
	@mkdir -p $(INTEG)/pc
	@echo "== pkg-config"
	export PKG_CONFIG_PATH=$(TEST_PREFIX)/lib/pkgconfig; pc=$(PKG_CONFIG_BIN); \
	  libdir=$$($$pc --variable=libdir citra) && \
	  echo "citra $$($$pc --modversion citra): $$($$pc --cflags --libs citra)" && \
	  $(CC) -std=c11 -O2 -Wall -Wextra -Werror tests/install/consumer.c -o $(INTEG)/pc/consumer_c \
	    $$($$pc --cflags --libs citra) -Wl,-rpath,$$libdir && \
	  $(CXX) -std=c++17 -O2 -Wall -Wextra -Werror tests/install/consumer.cpp -o $(INTEG)/pc/consumer_cpp \
	    $$($$pc --cflags --libs citra) -Wl,-rpath,$$libdir
	env -u CITRA_ONNXRUNTIME -u ORT_DYLIB_PATH $(INTEG)/pc/consumer_c $(TEST_PREFIX)
	env -u CITRA_ONNXRUNTIME -u ORT_DYLIB_PATH $(INTEG)/pc/consumer_cpp $(TEST_PREFIX)
	@echo "== CMake (find_package(citra), citra::citra and citra::citra_static)"
	cm=$(CMAKE_BIN); $$cm -S tests/install -B $(INTEG)/consumers -DCMAKE_PREFIX_PATH=$(TEST_PREFIX) \
	    -DCMAKE_BUILD_TYPE=Release -DCMAKE_C_COMPILER=$(CC) -DCMAKE_CXX_COMPILER=$(CXX) > $(INTEG)/cmake.log && \
	  $$cm --build $(INTEG)/consumers -j 2 > $(INTEG)/cmake-build.log || { cat $(INTEG)/cmake*.log; exit 1; }
	env -u CITRA_ONNXRUNTIME -u ORT_DYLIB_PATH $(INTEG)/consumers/consumer_c $(TEST_PREFIX)
	env -u CITRA_ONNXRUNTIME -u ORT_DYLIB_PATH $(INTEG)/consumers/consumer_cpp $(TEST_PREFIX)
	env -u ORT_DYLIB_PATH CITRA_ONNXRUNTIME=$(TEST_PREFIX)/lib/libonnxruntime.so \
	  $(INTEG)/consumers/consumer_c_static $(TEST_PREFIX)
	@echo "test-install: OK"

# The citra_sumo component (include/citra_sumo.hpp, sumo/): one source built
# over libsumo and over libtraci (-DCITRA_SUMO_LIBTRACI).
SUMO_COMPONENT_SRC := sumo/cosim.cpp sumo/route.hpp include/citra_sumo.hpp include/citra.hpp include/citra.h
SUMO_CXXFLAGS := -std=c++17 -O2 -Wall -Wextra -Werror -Iinclude
$(INTEG)/libcitra_sumo.so: $(SUMO_COMPONENT_SRC) $(PYENV)/.installed | lib $(INTEG)
	$(CXX) $(SUMO_CXXFLAGS) -fPIC -shared -Isumo -I$(SUMO_INC) sumo/cosim.cpp -o $@ \
	  -Wl,-soname,libcitra_sumo.so -Wl,-rpath,'$$ORIGIN' -L$(SUMO_LIB) -lsumocpp -Wl,-rpath,$(SUMO_LIB) $(LDFLAGS_CITRA)
$(INTEG)/libcitra_sumo_traci.so: $(SUMO_COMPONENT_SRC) $(PYENV)/.installed | lib $(INTEG)
	$(CXX) $(SUMO_CXXFLAGS) -DCITRA_SUMO_LIBTRACI -fPIC -shared -Isumo -I$(SUMO_INC) sumo/cosim.cpp -o $@ \
	  -Wl,-soname,libcitra_sumo_traci.so -Wl,-rpath,'$$ORIGIN' -L$(SUMO_LIB) -ltracicpp -Wl,-rpath,$(SUMO_LIB) $(LDFLAGS_CITRA)
sumo-component: $(INTEG)/libcitra_sumo.so $(INTEG)/libcitra_sumo_traci.so

# install_sumo_tree(root, prefix): the component beside an installed libcitra.
define install_sumo_tree
	install -d $(1)/lib/pkgconfig $(1)/lib/cmake/citra_sumo $(1)/include
	install -m 755 $(INTEG)/libcitra_sumo.so $(INTEG)/libcitra_sumo_traci.so $(1)/lib/
	install -m 644 include/citra_sumo.hpp $(1)/include/
	for b in citra_sumo:libsumo citra_sumo_traci:libtraci; do \
	  sed -e 's|@PREFIX@|$(2)|g' -e 's|@VERSION@|$(CITRA_VERSION)|g' -e "s|@LIB@|$${b%%:*}|g" -e "s|@BACKEND@|$${b##*:}|g" \
	    packaging/citra_sumo.pc.in > $(1)/lib/pkgconfig/$${b%%:*}.pc; done
	sed -e 's|@VERSION@|$(CITRA_VERSION)|g' packaging/citra_sumoConfig.cmake.in > $(1)/lib/cmake/citra_sumo/citra_sumoConfig.cmake
	sed -e 's|@VERSION@|$(CITRA_VERSION)|g' packaging/citraConfigVersion.cmake.in > $(1)/lib/cmake/citra_sumo/citra_sumoConfigVersion.cmake
endef

# After `make install` into the same PREFIX (needs a SUMO to build against).
install-sumo: sumo-component
	$(call install_sumo_tree,$(DESTDIR)$(PREFIX),$(PREFIX))

# The co-simulation program, a thin main() over the component (no SUMO header).
SUMO_COMPONENT_LD = -L$(INTEG) -Wl,-rpath,$(CURDIR)/$(INTEG) $(LDFLAGS_CITRA)
$(INTEG)/sumo_cosim: examples_c/sumo_cosim.cpp include/citra_sumo.hpp $(INTEG)/libcitra_sumo.so
	$(CXX) $(SUMO_CXXFLAGS) $< -o $@ -lcitra_sumo $(SUMO_COMPONENT_LD)
$(INTEG)/sumo_cosim_traci: examples_c/sumo_cosim.cpp include/citra_sumo.hpp $(INTEG)/libcitra_sumo_traci.so
	$(CXX) $(SUMO_CXXFLAGS) $< -o $@ -lcitra_sumo_traci $(SUMO_COMPONENT_LD)

$(INTEG)/test_frames: tests/sumo/test_frames.cpp include/citra.hpp include/citra.h | lib $(INTEG)
	$(CXX) -std=c++17 -O2 -Wall -Wextra -Werror -Iinclude $< -o $@ $(LDFLAGS_CITRA)

$(BUILD)/sumo/grid.rou.xml: tests/sumo/make_grid.sh $(PYENV)/.installed
	tests/sumo/make_grid.sh $(PYENV)/bin/python $(BUILD)/sumo

# Fails on crashes and citra/SUMO errors (non-zero exit), not on collisions.
# SUMO_MODEL=FILE.onnx runs another model (default: the embedded one), SUMO_SEED=N
# another seed (SUMO's, the car selection's, the model's noise; the gate runs 1-5); SUMO's
# own statistics (collisions, emergency braking, teleports) go to stats.xml
# and are printed after the report (the gate reads both: evaluate.py gate --parts sumo);
# SUMO's warnings go to sumo-warnings.log (and, with everything on stderr, to stderr.txt).
# 3000 steps (300 s) so every trip can be driven to its end: the 60 trips depart
# over 90 s and SUMO alone has them all arrived after 201.6 s (the run stops when
# the net is empty); at the former 120 s SUMO alone brought only 29 of 60 to
# their route's end, which made the gate's route-end fraction meaningless.
SUMO_STEPS ?= 3000
SUMO_MODEL ?=
SUMO_SHARE ?= 0.5
SUMO_SEED ?= 1
# SUMO counts a lane collision when a follower comes within its minGap (2.5 m) of the
# leader, its check on its own car-following model; 0 counts contacts only (onnx/EVAL.md,
# "SUMO collisions: contacts"). SUMO_MINGAP_FACTOR=-1 gives SUMO's default rule.
SUMO_MINGAP_FACTOR ?= 0
# What the driven cars are told of their speed: none (default) or lane-limit (docs/sumo.md, "Target speeds").
SUMO_TARGET_SPEED ?= none
# Scale of the model's latent noise (1: as trained; the gate passes evaluate.py --latent-scale).
SUMO_LATENT_SCALE ?= 1
test-sumo: $(INTEG)/test_frames $(INTEG)/sumo_cosim $(BUILD)/sumo/grid.rou.xml
	$(INTEG)/test_frames
	$(SUMO_ENV) $(INTEG)/sumo_cosim --net $(BUILD)/sumo/grid.net.xml --routes $(BUILD)/sumo/grid.rou.xml \
	  --share $(SUMO_SHARE) --steps $(SUMO_STEPS) --seed $(SUMO_SEED) --target-speed $(SUMO_TARGET_SPEED) --latent-scale $(SUMO_LATENT_SCALE) --png $(BUILD)/sumo/cosim.png $(if $(SUMO_MODEL),--model $(SUMO_MODEL)) \
	  --sumo-log $(CURDIR)/$(BUILD)/sumo/sumo-warnings.log \
	  --sumo-arg --statistic-output --sumo-arg $(CURDIR)/$(BUILD)/sumo/stats.xml \
	  --sumo-arg --collision.check-junctions --sumo-arg true --sumo-arg --collision.mingap-factor --sumo-arg $(SUMO_MINGAP_FACTOR) \
	  > $(BUILD)/sumo/report.txt 2> $(BUILD)/sumo/stderr.txt \
	  || { cat $(BUILD)/sumo/report.txt; tail -20 $(BUILD)/sumo/stderr.txt; exit 1; }
	@cat $(BUILD)/sumo/report.txt
	@grep -o '<safety [^>]*>\|<teleports [^>]*>' $(BUILD)/sumo/stats.xml

# The component's own tests (tests/sumo/test_component.cpp), one SUMO run per
# case; then libtraci against a `sumo` server on loopback (port SUMO_TEST_PORT).
SUMO_TEST_PORT ?= 38513
$(INTEG)/test_component: tests/sumo/test_component.cpp include/citra_sumo.hpp $(INTEG)/libcitra_sumo.so
	$(CXX) $(SUMO_CXXFLAGS) -I$(SUMO_INC) $< -o $@ -lcitra_sumo -L$(SUMO_LIB) -lsumocpp -Wl,-rpath,$(SUMO_LIB) $(SUMO_COMPONENT_LD)
$(INTEG)/test_component_traci: tests/sumo/test_component.cpp include/citra_sumo.hpp $(INTEG)/libcitra_sumo_traci.so
	$(CXX) $(SUMO_CXXFLAGS) -DCITRA_SUMO_LIBTRACI -I$(SUMO_INC) $< -o $@ -lcitra_sumo_traci -L$(SUMO_LIB) -ltracicpp \
	  -Wl,-rpath,$(SUMO_LIB) $(SUMO_COMPONENT_LD)
$(BUILD)/sumo/spider.rou.xml: tests/sumo/make_unsignalised.sh $(BUILD)/sumo/grid.rou.xml
	tests/sumo/make_unsignalised.sh $(PYENV)/bin/python $(BUILD)/sumo

SUMO_COMPONENT_CASES := grid unsignalised handback reroute select steplength sumocfg
test-sumo-component: $(INTEG)/test_component $(INTEG)/test_component_traci $(INTEG)/sumo_cosim_traci $(BUILD)/sumo/spider.rou.xml \
  $(PYENV)/.integration-tools
	@export $(SUMO_ENV); for c in $(SUMO_COMPONENT_CASES); do \
	  $(INTEG)/test_component $$c $(BUILD)/sumo || exit 1; done
	@echo "== libtraci: a sumo server on 127.0.0.1:$(SUMO_TEST_PORT), the component as its client"
	export $(SUMO_ENV); $$SUMO_HOME/bin/sumo -n $(BUILD)/sumo/grid.net.xml -r $(BUILD)/sumo/grid.rou.xml \
	  --step-length 0.1 --no-step-log true --no-warnings true --collision.action warn \
	  --remote-port $(SUMO_TEST_PORT) > $(BUILD)/sumo/traci-server.log 2>&1 & server=$$!; \
	  $(INTEG)/test_component_traci traci $(BUILD)/sumo $(SUMO_TEST_PORT); rc=$$?; wait $$server || rc=1; exit $$rc
	@echo "== beside another TraCI client: sumo --num-clients 2, the program as client 1, tests/sumo/other_client.py as 2"
	export $(SUMO_ENV); $$SUMO_HOME/bin/sumo -n $(BUILD)/sumo/grid.net.xml -r $(BUILD)/sumo/grid.rou.xml \
	  --step-length 0.1 --no-step-log true --no-warnings true --remote-port $(SUMO_TEST_PORT) --num-clients 2 \
	  > $(BUILD)/sumo/traci-server2.log 2>&1 & server=$$!; \
	  $(PYENV)/bin/python tests/sumo/other_client.py $(SUMO_TEST_PORT) 400 & other=$$!; \
	  $(INTEG)/sumo_cosim_traci --port $(SUMO_TEST_PORT) --order 1 --steps 400 --share 0.5 > $(BUILD)/sumo/report-2clients.txt; rc=$$?; \
	  wait $$other || rc=1; wait $$server || rc=1; grep -E 'vehicles  ' $(BUILD)/sumo/report-2clients.txt; exit $$rc
	@echo "== the thin program over libtraci (SUMO started by libtraci)"
	$(SUMO_ENV) $(INTEG)/sumo_cosim_traci --sumocfg $(BUILD)/sumo/gz/grid.sumocfg --steps 300 --share 0.5 > $(BUILD)/sumo/report-traci.txt \
	  || { cat $(BUILD)/sumo/report-traci.txt; exit 1; }
	@grep -E 'backend|vehicles  |reached' $(BUILD)/sumo/report-traci.txt
	@echo "== installed: the program built through pkg-config citra_sumo against build/prefix-sumo"
	rm -rf $(BUILD)/prefix-sumo
	$(call install_tree,$(CURDIR)/$(BUILD)/prefix-sumo,$(CURDIR)/$(BUILD)/prefix-sumo)
	$(call install_sumo_tree,$(CURDIR)/$(BUILD)/prefix-sumo,$(CURDIR)/$(BUILD)/prefix-sumo)
	export PKG_CONFIG_PATH=$(CURDIR)/$(BUILD)/prefix-sumo/lib/pkgconfig; pc=$(PKG_CONFIG_BIN); \
	  $(CXX) $(SUMO_CXXFLAGS) examples_c/sumo_cosim.cpp -o $(INTEG)/sumo_cosim_installed \
	    $$($$pc --cflags --libs citra_sumo) -Wl,-rpath,$$($$pc --variable=libdir citra_sumo)
	$(SUMO_ENV) $(INTEG)/sumo_cosim_installed --sumocfg $(BUILD)/sumo/gz/grid.sumocfg --steps 100 | grep -E 'backend|vehicles  '
	@echo "test-sumo-component: OK"

# The long run: SUMO's Braunschweig city net (tools/game/bs3d, OSM-derived,
# 1.6 x 2.1 km) with 375 validated random passenger trips over 300 s.
CITY_STEPS ?= 3600
CITY_SHARE ?= 0.5
sumo-city: $(INTEG)/sumo_cosim
	@mkdir -p $(BUILD)/sumo-city
	sp=$(SUMO_DIR); export $(SUMO_ENV); cd $(BUILD)/sumo-city && \
	  $(CURDIR)/$(PYENV)/bin/python $$sp/tools/randomTrips.py -n $$sp/tools/game/bs3d/bs.net.xml \
	    -r bs.rou.xml -o bs.trips.xml --seed 11 --begin 0 --end 300 --period 0.8 --fringe-factor 10 \
	    --min-distance 600 --vclass passenger --validate \
	    --trip-attributes 'departLane="best" departSpeed="max"' > randomTrips.log 2>&1
	sp=$(SUMO_DIR); $(SUMO_ENV) $(INTEG)/sumo_cosim --net $$sp/tools/game/bs3d/bs.net.xml \
	  --routes $(BUILD)/sumo-city/bs.rou.xml --share $(CITY_SHARE) --steps $(CITY_STEPS) --seed 1 \
	  --png $(BUILD)/sumo-city/bs.png $(if $(SUMO_MODEL),--model $(SUMO_MODEL)) \
	  --sumo-arg --statistic-output --sumo-arg $(CURDIR)/$(BUILD)/sumo-city/stats.xml \
	  --sumo-arg --collision.check-junctions --sumo-arg true > $(BUILD)/sumo-city/report.txt \
	  || { cat $(BUILD)/sumo-city/report.txt; exit 1; }
	@cat $(BUILD)/sumo-city/report.txt
	@grep -o '<safety [^>]*>\|<teleports [^>]*>' $(BUILD)/sumo-city/stats.xml

# Game-engine pattern: fixed 10 Hz steps on a worker thread, 60 FPS interpolated frames.
$(INTEG)/game_loop: examples_c/game_loop.c include/citra.h | lib $(INTEG)
	$(CC) -std=c11 -O2 -Wall -Wextra -Werror -Iinclude $< -o $@ -pthread $(LDFLAGS_CITRA)

test-game-loop: $(INTEG)/game_loop
	rm -rf $(BUILD)/game_loop
	$(INTEG)/game_loop --out $(BUILD)/game_loop --seconds 3 --threaded
	$(INTEG)/game_loop --out $(BUILD)/game_loop/single --seconds 1
	@n=$$(ls $(BUILD)/game_loop/frame_*.png | wc -l); test $$n -ge 10 || { echo "only $$n frames"; exit 1; }; \
	  echo "test-game-loop: OK ($$n PNG frames in $(BUILD)/game_loop/)"
