# spsw — top-level GNU Makefile.
#
#   make            build libraries, examples and tests into build/
#   make demo       set up, build, render brainsmall.den through a server and nodes
#   make test       set up, build, run every test (cmocka, integration, pytest)
#   make asan       the cmocka suites under AddressSanitizer + UBSan (build/asan)
#   make install    PREFIX=/usr/local DESTDIR= LIBDIR=$(PREFIX)/lib (see "install" below)
#   make uninstall / clean
#
# Layers (see docs and include/): lib/core -> libspsw (C11, libm, pthreads,
# optional zlib); lib/gl -> libspsw-gl (OSMesa, server side only); lib/net ->
# libspsw-net (libzmq).  Layer makefiles live in mk/*.mk and are included.

PREFIX      ?= /usr/local
LIBDIR      ?= $(PREFIX)/lib
INCLUDEDIR  ?= $(PREFIX)/include
BINDIR      ?= $(PREFIX)/bin
PKGCONFIGDIR ?= $(LIBDIR)/pkgconfig
DESTDIR     ?=

BUILD       ?= build
CC          ?= cc
PKG_CONFIG  ?= pkg-config
PYTHON      ?= python3

VERSION_MAJOR := $(shell sed -n 's/^\#define SPSW_VERSION_MAJOR \([0-9]*\)/\1/p' include/spsw.h)
VERSION_MINOR := $(shell sed -n 's/^\#define SPSW_VERSION_MINOR \([0-9]*\)/\1/p' include/spsw.h)
VERSION_PATCH := $(shell sed -n 's/^\#define SPSW_VERSION_PATCH \([0-9]*\)/\1/p' include/spsw.h)
VERSION     := $(VERSION_MAJOR).$(VERSION_MINOR).$(VERSION_PATCH)

# Optional dependencies, detected once.
HAVE_ZLIB   ?= $(shell $(PKG_CONFIG) --exists zlib 2>/dev/null && echo 1 || echo 0)
HAVE_OSMESA ?= $(shell $(PKG_CONFIG) --exists osmesa 2>/dev/null && echo 1 || echo 0)
HAVE_ZMQ    ?= $(shell $(PKG_CONFIG) --exists libzmq 2>/dev/null && echo 1 || echo 0)
HAVE_CMOCKA ?= $(shell $(PKG_CONFIG) --exists cmocka 2>/dev/null && echo 1 || echo 0)

WARN        := -Wall -Wextra -Wshadow -Wpointer-arith -Wstrict-prototypes -Wmissing-prototypes
OPT         ?= -O2
CFLAGS      ?= $(OPT) -g
SPSW_CFLAGS := -std=c11 -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE $(WARN) -Iinclude -pthread
ifeq ($(SAN),1)
SPSW_CFLAGS += -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined
SAN_LDFLAGS := -fsanitize=address,undefined
endif
LIB_CFLAGS  := $(SPSW_CFLAGS) -fPIC -fvisibility=hidden -DSPSW_BUILDING
LDLIBS_CORE := -lm -pthread
ifeq ($(HAVE_ZLIB),1)
LIB_CFLAGS  += -DSPSW_HAVE_ZLIB
LDLIBS_CORE += -lz
endif
ALL_LDFLAGS  = $(LDFLAGS) $(SAN_LDFLAGS)

# ---------------------------------------------------------------- core library
# lib/common (allocation, clocks, error buffers) goes into every library.
COMMON_SRC  := $(wildcard lib/common/*.c)
COMMON_OBJ  := $(COMMON_SRC:%.c=$(BUILD)/obj/%.o)
CORE_SRC    := $(wildcard lib/core/*.c)
CORE_OBJ    := $(CORE_SRC:%.c=$(BUILD)/obj/%.o) $(COMMON_OBJ)
CORE_SONAME := libspsw.so.$(VERSION_MAJOR)
CORE_SO     := $(BUILD)/lib/libspsw.so.$(VERSION)
CORE_A      := $(BUILD)/lib/libspsw.a

# Things the layer makefiles append to.
ALL_TARGETS    := $(CORE_SO) $(BUILD)/lib/libspsw.so $(CORE_A) $(BUILD)/lib/spsw.pc
CMOCKA_TESTS   :=
INSTALL_HEADERS := include/spsw.h
INSTALL_LIBS   :=
INSTALL_BINS   :=

.PHONY: all lib demo test check run-tests asan asan-run setup install uninstall clean bench insitu-demo pytest

all: lib

$(BUILD)/obj/%.o: %.c
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(LIB_CFLAGS) $(CFLAGS) -MMD -MP -c $< -o $@

$(CORE_SO): $(CORE_OBJ)
	@mkdir -p $(dir $@)
	$(CC) -shared -Wl,-soname,$(CORE_SONAME) $(ALL_LDFLAGS) -o $@ $(CORE_OBJ) $(LDLIBS_CORE)

$(BUILD)/lib/libspsw.so: $(CORE_SO)
	ln -sf libspsw.so.$(VERSION) $(BUILD)/lib/$(CORE_SONAME)
	ln -sf $(CORE_SONAME) $@

$(CORE_A): $(CORE_OBJ)
	@mkdir -p $(dir $@)
	rm -f $@ && $(AR) rcs $@ $(CORE_OBJ)

# pkg-config files, written for the PREFIX/LIBDIR/INCLUDEDIR in force (again
# at install): $(call write_pc,FILE,NAME,DESCRIPTION,REQUIRES,REQUIRES.PRIVATE,LIBS,LIBS.PRIVATE).
# Libs carries PC_RPATH: -Wl,-rpath,LIBDIR when LIBDIR is not a directory the
# dynamic loader searches anyway, so that a program built with
# `pkg-config --libs spsw` runs with no LD_LIBRARY_PATH (PC_RPATH= leaves it out).
COMMA       := ,
SYSTEM_LIBDIRS := /lib /lib64 /usr/lib /usr/lib64 $(addprefix /usr/lib/,$(shell $(CC) -print-multiarch 2>/dev/null))
PC_RPATH    ?= $(if $(filter $(SYSTEM_LIBDIRS),$(patsubst %/,%,$(LIBDIR))),,-Wl$(COMMA)-rpath$(COMMA)$${libdir})
define write_pc
	printf '%s\n' 'prefix=$(PREFIX)' 'libdir=$(LIBDIR)' 'includedir=$(INCLUDEDIR)' '' \
	  'Name: $(2)' 'Description: $(3)' 'Version: $(VERSION)' \
	  $(if $(4),'Requires: $(4)') $(if $(5),'Requires.private: $(5)') \
	  'Libs: -L$${libdir} $(6) $(PC_RPATH)' $(if $(7),'Libs.private: $(7)') 'Cflags: -I$${includedir}' > $(1)
endef
PC_CORE = $(call write_pc,$(1),spsw,parallel volume rendering by spatially partitioned shear-warp,,,-lspsw,$(LDLIBS_CORE))
$(BUILD)/lib/spsw.pc: Makefile
	@mkdir -p $(dir $@)
	$(call PC_CORE,$@)

# Command-line, ABI and install checks of the core (after the cmocka suites).
RUN_TEST_HOOKS += cli-check
.PHONY: cli-check
cli-check: $(BUILD)/bin/spsw-render $(BUILD)/bin/spsw-tf-strips $(CORE_SO) $(BUILD)/lib/libspsw.so
	@echo "== cli-check"; BUILD=$(BUILD) sh tests/cli/run.sh

# Layer makefiles, in this order: a file may use what the files before it
# define (insitu.mk uses net.mk's libraries, bench.mk and python.mk the
# test hooks of all of them; fuzz.mk the core and net sources).  A new
# mk/*.mk not listed here is read last.
MK_ORDER := gl net insitu mpi python bench fuzz
-include $(MK_ORDER:%=mk/%.mk)
-include $(sort $(filter-out $(MK_ORDER:%=mk/%.mk),$(wildcard mk/*.mk)))

# Programs and tests link the static core (no rpath games, works under ASan).
PROG_CFLAGS := $(SPSW_CFLAGS)
$(BUILD)/bin/spsw-render: examples/spsw-render.c examples/cli_common.c examples/cli_common.h $(CORE_A) $(RENDER_EXTRA_DEPS)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(PROG_CFLAGS) $(RENDER_EXTRA_CFLAGS) $(CFLAGS) -o $@ examples/spsw-render.c examples/cli_common.c \
	  $(RENDER_EXTRA_LIBS) $(CORE_A) $(ALL_LDFLAGS) $(LDLIBS_CORE)
ALL_TARGETS += $(BUILD)/bin/spsw-render
INSTALL_BINS += $(BUILD)/bin/spsw-render

# spsw-synth: synthetic volume files of any size, written a few rows at a time.
$(BUILD)/bin/spsw-synth: examples/spsw-synth.c examples/cli_common.c examples/cli_common.h $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(PROG_CFLAGS) $(if $(filter 1,$(HAVE_ZLIB)),-DSPSW_SYNTH_ZLIB) $(CFLAGS) -o $@ examples/spsw-synth.c \
	  examples/cli_common.c $(CORE_A) $(ALL_LDFLAGS) $(LDLIBS_CORE)
ALL_TARGETS += $(BUILD)/bin/spsw-synth
INSTALL_BINS += $(BUILD)/bin/spsw-synth

# The README's API example, built so that it cannot rot.
$(BUILD)/bin/spsw-example-minimal: examples/minimal.c $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(PROG_CFLAGS) $(CFLAGS) -o $@ $< $(CORE_A) $(ALL_LDFLAGS) $(LDLIBS_CORE)
ALL_TARGETS += $(BUILD)/bin/spsw-example-minimal

# The strips of docs/TF.md (colormaps, opacity presets, whole presets), drawn
# by the library itself; the PNGs are committed, `make tf-strips` redraws them.
.PHONY: tf-strips
$(BUILD)/bin/spsw-tf-strips: scripts/tf-strips.c $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(PROG_CFLAGS) $(CFLAGS) -o $@ $< $(CORE_A) $(ALL_LDFLAGS) $(LDLIBS_CORE)
ALL_TARGETS += $(BUILD)/bin/spsw-tf-strips
tf-strips: $(BUILD)/bin/spsw-tf-strips
	$(BUILD)/bin/spsw-tf-strips docs/img

# cmocka suites of the core: tests/core/test_*.c, each one binary.
ifeq ($(HAVE_CMOCKA),1)
CORE_TESTS := $(patsubst tests/core/%.c,$(BUILD)/tests/%,$(wildcard tests/core/test_*.c))
$(BUILD)/tests/%: tests/core/%.c tests/core/testutil.h tests/testdata.h $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(PROG_CFLAGS) -Ilib/core -Itests/core $(CFLAGS) -o $@ $< $(CORE_A) \
	  $(ALL_LDFLAGS) $$($(PKG_CONFIG) --libs cmocka) $(LDLIBS_CORE)
CMOCKA_TESTS += $(CORE_TESTS)
endif

lib: $(ALL_TARGETS) $(CMOCKA_TESTS)

# ---------------------------------------------------------------- the two commands
setup:
	@sh scripts/setup.sh

demo: setup
	@$(MAKE) --no-print-directory all
	@sh scripts/demo.sh

test: setup
	@$(MAKE) --no-print-directory all
	@$(MAKE) --no-print-directory run-tests

check: test

# Every cmocka suite; then the layer hooks (integration, pytest) appended as
# prerequisites of run-tests by mk/*.mk via RUN_TEST_HOOKS.  Each runner's
# output goes to the terminal and to $(BUILD)/test-logs/; scripts/test-summary.sh
# then prints one total of passed / failed / skipped over all runners, the
# reason of every skip, and as its last line "N passed, N failed, N skipped"
# (under CI=true a skip of a test whose dependency the set-up installs fails).
# Layers that vanish because a dependency is missing count as skipped.
SKIPPED_LAYERS :=
ifneq ($(HAVE_CMOCKA),1)
SKIPPED_LAYERS += "cmocka suites (tests/core, tests/gl, tests/net): libcmocka not found by pkg-config (libcmocka-dev)"
endif
ifneq ($(HAVE_OSMESA),1)
SKIPPED_LAYERS += "GL warp tests (tests/gl): OSMesa not found by pkg-config (libosmesa6-dev)"
endif
ifneq ($(HAVE_ZMQ),1)
SKIPPED_LAYERS += "transport and in-situ tests (tests/net, tests/integration, tests/insitu): libzmq not found by pkg-config (libzmq3-dev)"
endif
TEST_LOGS := $(BUILD)/test-logs
run-tests: $(CMOCKA_TESTS)
	@rm -rf $(TEST_LOGS) && mkdir -p $(TEST_LOGS); \
	for t in $(CMOCKA_TESTS); do \
	  echo "== $$t"; \
	  { SPSW_DATA_DIR=$(CURDIR)/tests/data timeout 900 $$t 2>&1; echo "SPSW-RUNNER-EXIT: $$?"; } \
	    | tee $(TEST_LOGS)/$$(basename $$t).log | grep -v '^SPSW-RUNNER-EXIT'; \
	done; \
	for h in $(RUN_TEST_HOOKS); do \
	  { $(MAKE) --no-print-directory $$h 2>&1; echo "SPSW-RUNNER-EXIT: $$?"; } \
	    | tee $(TEST_LOGS)/$$h.log | grep -v '^SPSW-RUNNER-EXIT'; \
	done; \
	for l in $(SKIPPED_LAYERS); do echo "SPSW-SKIPPED-RUNNER: $$l"; done > $(TEST_LOGS)/missing-layers.log; \
	if [ -s $(TEST_LOGS)/missing-layers.log ]; then echo "SPSW-RUNNER-EXIT: 0" >> $(TEST_LOGS)/missing-layers.log; \
	else rm -f $(TEST_LOGS)/missing-layers.log; fi; \
	sh scripts/test-summary.sh $(TEST_LOGS)

# Mutation testing (docs/QUALITY.md): every mutation of tests/mutations/mutations.txt
# applied in a scratch copy of the tree must make its suites fail.  Minutes; not in CI.
.PHONY: mutation-check
mutation-check: setup
	@$(PYTHON) scripts/mutation-check.py

asan:
	@$(MAKE) --no-print-directory BUILD=build/asan SAN=1 OPT=-O1 HAVE_OSMESA=0 asan-run

# (inside the sanitizer build: CMOCKA_TESTS are the build/asan binaries)
asan-run: lib
	@fail=0; for t in $(CMOCKA_TESTS); do \
	  echo "== $$t (asan+ubsan)"; SPSW_TEST_QUICK=1 ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 \
	  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 timeout 1800 $$t || fail=1; \
	done; \
	if [ $$fail -ne 0 ]; then echo "ASAN SUITE FAILED"; exit 1; fi; echo "ASAN SUITE CLEAN"

# ---------------------------------------------------------------- install
# make install PREFIX=/usr/local [DESTDIR=] [LIBDIR=] [INCLUDEDIR=] [BINDIR=]
# [MANDIR=] [PC_RPATH=]: the public headers; every library that was built,
# shared (with its SONAME links) and static, each with its pkg-config file
# (spsw, spsw-gl, spsw-net); every program that was built (spsw-grayscott
# too when mpicc was found); a man page per program, generated from its
# --help by man/help2man.sh.
# Finding the libraries at run time, with no LD_LIBRARY_PATH or ldconfig:
# the programs link the static libraries, so they need no libspsw*.so;
# libspsw-gl.so and libspsw-net.so carry RUNPATH $ORIGIN (they find
# libspsw.so.0 next to them); a program built with `pkg-config --libs` gets
# -Wl,-rpath,LIBDIR from PC_RPATH (see write_pc above).
MANDIR      ?= $(PREFIX)/share/man
MAN1DIR     ?= $(MANDIR)/man1
MAN_PAGES    = $(patsubst $(BUILD)/bin/%,$(BUILD)/man/%.1,$(INSTALL_BINS))
PC_GL  = $(call write_pc,$(1),spsw-gl,the spsw warp by OpenGL texture mapping through OSMesa,spsw,osmesa,-lspsw-gl,)
PC_NET = $(call write_pc,$(1),spsw-net,the spsw server and render nodes over ZeroMQ,spsw libzmq,,-lspsw-net,)

ifdef GL_SO
$(GL_SO): private ALL_LDFLAGS = $(LDFLAGS) $(SAN_LDFLAGS) -Wl,-rpath,'$$ORIGIN'
endif
ifdef NET_SO
$(NET_SO): private ALL_LDFLAGS = $(LDFLAGS) $(SAN_LDFLAGS) -Wl,-rpath,'$$ORIGIN'
endif

$(BUILD)/man/%.1: $(BUILD)/bin/% man/help2man.sh
	@mkdir -p $(dir $@)
	sh man/help2man.sh $< > $@.tmp && mv $@.tmp $@

.PHONY: man
man: $(MAN_PAGES)

install: all man
	install -d $(DESTDIR)$(LIBDIR) $(DESTDIR)$(INCLUDEDIR) $(DESTDIR)$(BINDIR) $(DESTDIR)$(PKGCONFIGDIR) \
	  $(DESTDIR)$(MAN1DIR)
	install -m 644 $(INSTALL_HEADERS) $(DESTDIR)$(INCLUDEDIR)/
	install -m 755 $(CORE_SO) $(DESTDIR)$(LIBDIR)/
	ln -sf libspsw.so.$(VERSION) $(DESTDIR)$(LIBDIR)/$(CORE_SONAME)
	ln -sf $(CORE_SONAME) $(DESTDIR)$(LIBDIR)/libspsw.so
	install -m 644 $(CORE_A) $(DESTDIR)$(LIBDIR)/
	for l in $(INSTALL_LIBS); do cp -P $$l $(DESTDIR)$(LIBDIR)/; done
	$(call PC_CORE,$(DESTDIR)$(PKGCONFIGDIR)/spsw.pc)
	$(if $(GL_SO),$(call PC_GL,$(DESTDIR)$(PKGCONFIGDIR)/spsw-gl.pc))
	$(if $(NET_SO),$(call PC_NET,$(DESTDIR)$(PKGCONFIGDIR)/spsw-net.pc))
	install -m 755 $(INSTALL_BINS) $(DESTDIR)$(BINDIR)/
	install -m 644 $(MAN_PAGES) $(DESTDIR)$(MAN1DIR)/

uninstall:
	rm -f $(addprefix $(DESTDIR)$(INCLUDEDIR)/,$(notdir $(INSTALL_HEADERS)))
	rm -f $(DESTDIR)$(LIBDIR)/libspsw.so* $(DESTDIR)$(LIBDIR)/libspsw.a
	rm -f $(addprefix $(DESTDIR)$(LIBDIR)/,$(notdir $(INSTALL_LIBS)))
	rm -f $(addprefix $(DESTDIR)$(PKGCONFIGDIR)/,spsw.pc spsw-gl.pc spsw-net.pc)
	rm -f $(addprefix $(DESTDIR)$(BINDIR)/,$(notdir $(INSTALL_BINS)))
	rm -f $(addprefix $(DESTDIR)$(MAN1DIR)/,$(notdir $(MAN_PAGES)))

clean:
	rm -rf build

-include $(CORE_OBJ:.o=.d)
