# pitmill — build, test, demo, install.
#
# Layout drives the build, so adding a file never means editing this one:
#   common/*.c            -> libcommon.a      shared helpers (cleanup, atomic files, log)
#   planner/**/*.c *.cpp  -> libplanner.a     image -> pits -> order -> G-code (planner/README.md)
#   planner/cli/main.c    -> pitmill-planner  (other planner/cli/*.c -> libplannercli.a)
#   protocol/*.c          -> libprotocol.a    wire protocol shared by daemon and client
#   drivers/*.c           -> libdrivers.a     mill, spindle and USB drivers
#   drivers/sim/main.c    -> pitmill-sim      (other drivers/sim/*.c -> libsim.a)
#   daemon/main.c         -> pitmilld         (other daemon/*.c      -> libdaemon.a)
#   client/main.c         -> pitmill          (other client/*.c      -> libclient.a)
#   tests/unit/test_*.c   -> one test program each, run by tests/run
#   bench/*.c             -> one benchmark program each, run by `make bench`
#
# `make SANITIZE=1 ...` builds everything with ASan+UBSan into build-san/;
# `make WERROR=1` turns warnings into errors (CI does).

PREFIX   ?= /usr/local
DESTDIR  ?=
SYSCONFDIR ?= /etc
LIBEXECDIR ?= $(PREFIX)/libexec
CC       ?= cc
CXX      ?= c++

ifeq ($(SANITIZE),1)
BUILD    ?= build-san
SANFLAGS := -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined
OPT      ?= -O1
else
BUILD    ?= build
SANFLAGS :=
OPT      ?= -O2
endif

PKGS := OpenImageIO libmodbus libusb-1.0 libsystemd jansson inih eigen3 libacl

# A fresh machine: the first `make demo` or `make test` installs the Debian
# packages before anything asks pkg-config, because the flags below are
# computed while this file is read. tools/install-deps is quick and silent
# when everything is there. PITMILL_NO_DEPS=1 skips it (no root, offline).
ifeq ($(filter clean deps,$(MAKECMDGOALS))$(PITMILL_NO_DEPS),)
DEPS_STATUS := $(shell tools/install-deps --quiet >&2; echo $$?)
ifneq ($(DEPS_STATUS),0)
$(error tools/install-deps failed (status $(DEPS_STATUS)): the packages in tools/debian-packages.txt are needed; \
	install them, or run make PITMILL_NO_DEPS=1 where they are)
endif
endif
PKG_CFLAGS := $(shell pkg-config --cflags $(PKGS) 2>/dev/null)
PKG_LIBS   := $(shell pkg-config --libs $(PKGS) 2>/dev/null) -lgmp -lmpfr -lm -lpthread

# Where the binaries look for pitmill.conf, materials and machines: a header
# generated here and rewritten only when PREFIX or SYSCONFDIR change, so the
# dependency files rebuild what uses it, and `make install PREFIX=/usr` after
# a plain `make` installs binaries that look in /usr, not /usr/local.
PATHS_H := $(BUILD)/install_paths.h
$(shell mkdir -p $(BUILD) && printf '#define PITMILL_SYSCONFDIR "%s/pitmill"\n#define PITMILL_DATADIR "%s/share/pitmill"\n#define PITMILL_LIBEXECDIR "%s/pitmill"\n' \
	'$(SYSCONFDIR)' '$(PREFIX)' '$(LIBEXECDIR)' >$(PATHS_H).new && { cmp -s $(PATHS_H).new $(PATHS_H) || mv $(PATHS_H).new $(PATHS_H); }; \
	rm -f $(PATHS_H).new)

CPPFLAGS += -I. -I$(BUILD) -D_GNU_SOURCE
WARN     := -Wall -Wextra -Wno-unused-parameter
CFLAGS   += -std=c11 $(OPT) -g $(WARN) $(SANFLAGS) -MMD -MP
CXXFLAGS += -std=c++17 $(OPT) -g $(WARN) $(SANFLAGS) -MMD -MP -frounding-math
LDFLAGS  += $(SANFLAGS) -Wl,--as-needed
ifeq ($(WERROR),1)
CFLAGS   += -Werror
CXXFLAGS += -Werror
endif

# ---------------------------------------------------------------- sources
lib_srcs = $(filter-out $(2),$(wildcard $(1)/*.c) $(wildcard $(1)/*.cpp))
# planner/ and each of its stage folders, but not its program (planner/cli)
PLANNER_DIRS := planner $(filter-out planner/cli,$(patsubst %/,%,$(sort $(dir $(wildcard planner/*/*)))))
obj_of   = $(patsubst %,$(BUILD)/%.o,$(basename $(1)))

COMMON_SRC   := $(call lib_srcs,common)
PLANNER_SRC  := $(foreach d,$(PLANNER_DIRS),$(call lib_srcs,$(d)))
PLANNERCLI_SRC := $(call lib_srcs,planner/cli,planner/cli/main.c)
PROTOCOL_SRC := $(call lib_srcs,protocol)
DRIVERS_SRC  := $(call lib_srcs,drivers)
SIM_SRC      := $(call lib_srcs,drivers/sim,drivers/sim/main.c)
DAEMON_SRC   := $(call lib_srcs,daemon,daemon/main.c)
CLIENT_SRC   := $(call lib_srcs,client,client/main.c)

LIBNAMES := client daemon sim protocol drivers planner common
LIBS     := $(foreach l,$(LIBNAMES),$(BUILD)/lib$(l).a)
LINK_LIBS = -Wl,--start-group $(LIBS) -Wl,--end-group $(PKG_LIBS)

PROGRAMS := $(BUILD)/pitmill $(BUILD)/pitmilld $(BUILD)/pitmill-sim $(BUILD)/pitmill-planner

TEST_SRC := $(wildcard tests/unit/test_*.c)
TESTS    := $(patsubst tests/unit/%.c,$(BUILD)/tests/%,$(TEST_SRC))
HARNESS  := $(BUILD)/tests/harness.o

BENCH_SRC := $(wildcard bench/*.c)
BENCHES   := $(patsubst bench/%.c,$(BUILD)/bench/%,$(BENCH_SRC))

ALL_SRC := $(COMMON_SRC) $(PLANNER_SRC) $(PROTOCOL_SRC) $(DRIVERS_SRC) $(SIM_SRC) \
           $(DAEMON_SRC) $(CLIENT_SRC) $(PLANNERCLI_SRC) daemon/main.c client/main.c drivers/sim/main.c \
           planner/cli/main.c \
           $(TEST_SRC) tests/harness.c $(BENCH_SRC)

.PHONY: all test bench demo deps install clean check-warnings fuzz
.DEFAULT_GOAL := all
.SECONDARY:

all: $(PROGRAMS) $(TESTS) $(BENCHES)

# ---------------------------------------------------------------- rules
$(BUILD)/%.o: %.c
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(PKG_CFLAGS) $(CFLAGS) -c $< -o $@

$(BUILD)/%.o: %.cpp
	@mkdir -p $(dir $@)
	$(CXX) $(CPPFLAGS) $(PKG_CFLAGS) $(CXXFLAGS) -c $< -o $@

define static_lib
$(BUILD)/lib$(1).a: $(call obj_of,$(2))
	@mkdir -p $$(dir $$@)
	@rm -f $$@
	$$(AR) rcs $$@ $$^
endef
$(eval $(call static_lib,common,$(COMMON_SRC)))
$(eval $(call static_lib,planner,$(PLANNER_SRC)))
$(eval $(call static_lib,protocol,$(PROTOCOL_SRC)))
$(eval $(call static_lib,drivers,$(DRIVERS_SRC)))
$(eval $(call static_lib,sim,$(SIM_SRC)))
$(eval $(call static_lib,daemon,$(DAEMON_SRC)))
$(eval $(call static_lib,client,$(CLIENT_SRC)))
$(eval $(call static_lib,plannercli,$(PLANNERCLI_SRC)))

# Every program links what its objects reference and nothing more (static
# archives, --as-needed): only pitmill-planner pulls in the image decoder and
# CGAL, and with them OpenImageIO's hundreds of shared libraries.
# tests/integration/lean_programs checks that the others stay free of them.
$(BUILD)/pitmill: $(BUILD)/client/main.o $(LIBS)
	$(CXX) $(LDFLAGS) $< $(LINK_LIBS) -o $@
$(BUILD)/pitmilld: $(BUILD)/daemon/main.o $(LIBS)
	$(CXX) $(LDFLAGS) $< $(LINK_LIBS) -o $@
$(BUILD)/pitmill-planner: $(BUILD)/planner/cli/main.o $(BUILD)/libplannercli.a $(LIBS)
	$(CXX) $(LDFLAGS) $< $(BUILD)/libplannercli.a $(LINK_LIBS) -o $@
$(BUILD)/pitmill-sim: $(BUILD)/drivers/sim/main.o $(LIBS)
	$(CXX) $(LDFLAGS) $< $(LINK_LIBS) -o $@

$(BUILD)/tests/%: $(BUILD)/tests/unit/%.o $(HARNESS) $(LIBS)
	$(CXX) $(LDFLAGS) $< $(HARNESS) $(LINK_LIBS) -o $@

$(BUILD)/bench/%: $(BUILD)/bench/%.o $(LIBS)
	$(CXX) $(LDFLAGS) $< $(LINK_LIBS) -o $@

-include $(patsubst %.o,%.d,$(call obj_of,$(ALL_SRC)))

# ---------------------------------------------------------------- PITMILL-WEB
# web/*.c -> pitmill-web, the browser console (docs/web.md), and web/static/
# the page it serves. It talks to pitmilld only over its socket, so it links
# common/, protocol/ and the plan-option table (planner/plan_options.c, pure
# data), libmicrohttpd, jansson and libxcrypt: never the image stack or CGAL.
# Run from this build directory it serves the source tree's web/static.
WEB_SRC  := $(wildcard web/*.c)
WEB_OBJ  := $(call obj_of,$(WEB_SRC))
WEB_LINK := $(WEB_OBJ) $(BUILD)/planner/plan_options.o $(BUILD)/libprotocol.a $(BUILD)/libcommon.a
WEB_PKGS := libmicrohttpd jansson libxcrypt
$(WEB_OBJ): CPPFLAGS += $(shell pkg-config --cflags $(WEB_PKGS) 2>/dev/null) \
	-DPITMILL_WEB_BUILD_DIR='"$(abspath $(BUILD))"' -DPITMILL_WEB_SOURCE_STATIC='"$(CURDIR)/web/static"'
$(BUILD)/pitmill-web: $(WEB_LINK)
	$(CC) $(LDFLAGS) $(WEB_LINK) $(shell pkg-config --libs $(WEB_PKGS) 2>/dev/null) -lpthread -o $@
all: $(BUILD)/pitmill-web
-include $(WEB_OBJ:.o=.d)
install: install-web
.PHONY: install-web
install-web: $(BUILD)/pitmill-web
	install -d $(DESTDIR)$(PREFIX)/sbin $(DESTDIR)$(PREFIX)/share/pitmill/web
	install -m 0755 $(BUILD)/pitmill-web $(DESTDIR)$(PREFIX)/sbin/
	install -m 0644 web/static/* $(DESTDIR)$(PREFIX)/share/pitmill/web/
	install -d $(DESTDIR)$(SYSCONFDIR)/pitmill
	install -m 0644 etc/web.conf $(DESTDIR)$(SYSCONFDIR)/pitmill/web.conf.sample

# ---------------------------------------------------------------- targets
deps:
	@tools/install-deps

test: all
	@tests/run $(BUILD)

bench: all
	@for b in $(BENCHES); do echo "== $$b"; $$b || exit 1; done

demo: deps all
	@tools/demo $(BUILD)

install: $(PROGRAMS)
	install -d $(DESTDIR)$(PREFIX)/bin $(DESTDIR)$(PREFIX)/sbin $(DESTDIR)$(LIBEXECDIR)/pitmill
	install -m 0755 $(BUILD)/pitmill $(BUILD)/pitmill-sim $(DESTDIR)$(PREFIX)/bin/
	install -m 0755 $(BUILD)/pitmilld $(DESTDIR)$(PREFIX)/sbin/
	install -m 0755 $(BUILD)/pitmill-planner $(DESTDIR)$(LIBEXECDIR)/pitmill/
	install -d $(DESTDIR)$(SYSCONFDIR)/pitmill
	@if [ -f etc/pitmill.conf ]; then install -m 0644 etc/pitmill.conf $(DESTDIR)$(SYSCONFDIR)/pitmill/pitmill.conf.sample; fi
	install -d $(DESTDIR)$(PREFIX)/share/pitmill/materials $(DESTDIR)$(PREFIX)/share/pitmill/machines
	@for f in etc/materials/*.material; do [ -e "$$f" ] && install -m 0644 "$$f" $(DESTDIR)$(PREFIX)/share/pitmill/materials/; done; true
	@for f in etc/machines/*.machine; do [ -e "$$f" ] && install -m 0644 "$$f" $(DESTDIR)$(PREFIX)/share/pitmill/machines/; done; true
	install -d $(DESTDIR)$(PREFIX)/lib/systemd/system $(DESTDIR)$(PREFIX)/lib/sysusers.d $(DESTDIR)$(PREFIX)/lib/tmpfiles.d
	@for f in systemd/*.service systemd/*.socket; do [ -e "$$f" ] || continue; \
		sed 's|@SBINDIR@|$(PREFIX)/sbin|g' "$$f" >$(DESTDIR)$(PREFIX)/lib/systemd/system/$${f##*/}; \
		chmod 0644 $(DESTDIR)$(PREFIX)/lib/systemd/system/$${f##*/}; done; true
	@[ -e systemd/pitmill.sysusers ] && install -m 0644 systemd/pitmill.sysusers $(DESTDIR)$(PREFIX)/lib/sysusers.d/pitmill.conf; true
	@[ -e systemd/pitmill.tmpfiles ] && install -m 0644 systemd/pitmill.tmpfiles $(DESTDIR)$(PREFIX)/lib/tmpfiles.d/pitmill.conf; true
	@for f in docs/man/*.[1-8]; do [ -e "$$f" ] || continue; s=$${f##*.}; \
		install -d $(DESTDIR)$(PREFIX)/share/man/man$$s; \
		install -m 0644 "$$f" $(DESTDIR)$(PREFIX)/share/man/man$$s/; done; true

# libFuzzer targets (tests/fuzz/fuzz_*.c), built with clang into build-fuzz/
# from the protocol sources they test; tests/integration/fuzz runs them briefly.
FUZZ_SRC := $(wildcard tests/fuzz/fuzz_*.c)
FUZZERS  := $(patsubst tests/fuzz/%.c,build-fuzz/%,$(FUZZ_SRC))
FUZZ_FLAGS := -std=c11 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
fuzz: $(FUZZERS)
build-fuzz/fuzz_%: tests/fuzz/fuzz_%.c $(PROTOCOL_SRC) $(wildcard protocol/*.h)
	@mkdir -p $(dir $@)
	clang $(CPPFLAGS) $(FUZZ_FLAGS) $< $(PROTOCOL_SRC) -ljansson -o $@

clean:
	rm -rf build build-san build-fuzz
