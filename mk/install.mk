# Host integration (issue 6): install, packaging tests, SUMO co-simulation,
# game-loop example. Included by the Makefile (-include mk/*.mk); uses its
# PREFIX, BUILD, RELEASE, ORT_DIR, PYENV, LDFLAGS_CITRA and `lib` target.
#
#   make install [PREFIX=/usr/local] [DESTDIR=]  library, headers, pkg-config, CMake package, ONNX Runtime
#   make uninstall [PREFIX=...]
#   make test-install    install into build/prefix; build + run C and C++ consumers (pkg-config, CMake)
#   make test-sumo       frame-conversion test + SUMO co-simulation on tests/sumo's grid
#   make test-game-loop  10 Hz model inside a 60 FPS render loop, PNG frames in build/game_loop/
#   make sumo-city       the long co-simulation on SUMO's Braunschweig net (not part of the tests)
#
# cmake (and pkg-config, if the system lacks it) come from PyPI into
# build/pyenv, so a fresh machine needs no root and no apt-get.

INTEGRATION_TESTS := test-install test-sumo test-game-loop

.PHONY: install uninstall test-install test-sumo test-game-loop sumo-city $(INTEGRATION_TESTS)

DESTDIR ?=
CITRA_VERSION := $(shell sed -n 's/^version *= *"\([^"]*\)".*/\1/p' Cargo.toml | head -n 1)
INTEG := $(BUILD)/integ
TEST_PREFIX := $(CURDIR)/$(BUILD)/prefix
CMAKE_PIN := cmake==4.4.4
PKGCONF_PIN := pkgconf==3.0.7.post0
# SUMO from the eclipse-sumo wheel in build/pyenv (evaluated in recipes, after the venv exists).
SUMO_DIR = $$($(CURDIR)/$(PYENV)/bin/python -c 'import sumo, os; print(os.path.dirname(sumo.__file__))')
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

# The SUMO co-simulation, built against build/pyenv's libsumocpp.
$(INTEG)/sumo_cosim: examples_c/sumo_cosim.cpp include/citra.hpp include/citra.h $(PYENV)/.installed | lib $(INTEG)
	sp=$(SUMO_DIR); $(CXX) -std=c++17 -O2 -Wall -Wextra -Werror -Iinclude -I$$sp/include $< -o $@ \
	  -L$$sp/lib64 -lsumocpp -Wl,-rpath,$$sp/lib64 $(LDFLAGS_CITRA)

$(INTEG)/test_frames: tests/sumo/test_frames.cpp include/citra.hpp include/citra.h | lib $(INTEG)
	$(CXX) -std=c++17 -O2 -Wall -Wextra -Werror -Iinclude $< -o $@ $(LDFLAGS_CITRA)

$(BUILD)/sumo/grid.rou.xml: tests/sumo/make_grid.sh $(PYENV)/.installed
	tests/sumo/make_grid.sh $(PYENV)/bin/python $(BUILD)/sumo

# Fails on crashes and citra/SUMO errors (non-zero exit), not on collisions.
# SUMO_MODEL=FILE.onnx runs another model (default: the embedded one); SUMO's
# own statistics (collisions, emergency braking, teleports) go to stats.xml
# and are printed after the report (the gate reads both: evaluate.py gate --parts sumo).
SUMO_MODEL ?=
SUMO_SHARE ?= 0.5
test-sumo: $(INTEG)/test_frames $(INTEG)/sumo_cosim $(BUILD)/sumo/grid.rou.xml
	$(INTEG)/test_frames
	$(SUMO_ENV) $(INTEG)/sumo_cosim --net $(BUILD)/sumo/grid.net.xml --routes $(BUILD)/sumo/grid.rou.xml \
	  --share $(SUMO_SHARE) --steps 1200 --seed 1 --png $(BUILD)/sumo/cosim.png $(if $(SUMO_MODEL),--model $(SUMO_MODEL)) \
	  --sumo-arg --statistic-output --sumo-arg $(CURDIR)/$(BUILD)/sumo/stats.xml \
	  --sumo-arg --collision.check-junctions --sumo-arg true > $(BUILD)/sumo/report.txt \
	  || { cat $(BUILD)/sumo/report.txt; exit 1; }
	@cat $(BUILD)/sumo/report.txt
	@grep -o '<safety [^>]*>\|<teleports [^>]*>' $(BUILD)/sumo/stats.xml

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
