# mk/insitu.mk — in-situ mode (docs/INSITU.md): the in-situ server, the
# Gray–Scott MPI demo, their tests, `make insitu-demo`.
# The library part (lib/net/insitu.c) is built with libspsw-net by
# mk/net.mk.  Everything here needs libzmq; the MPI program needs mpicc.
# (Read after mk/net.mk: see MK_ORDER in the Makefile.)

INSITU_DIR := $(BUILD)/insitu
INSITU_P   ?= 4

ifeq ($(HAVE_ZMQ),1)

MPICC      ?= $(shell command -v mpicc 2>/dev/null)
INSITU_NET_A := $(BUILD)/lib/libspsw-net.a
INSITU_ZMQ_CFLAGS := $(shell $(PKG_CONFIG) --cflags libzmq 2>/dev/null)
INSITU_ZMQ_LIBS   := $(shell $(PKG_CONFIG) --libs libzmq 2>/dev/null)
INSITU_LIBS = $(INSITU_NET_A) $(CORE_A) $(ALL_LDFLAGS) $(INSITU_ZMQ_LIBS) $(LDLIBS_CORE)

$(BUILD)/bin/spsw-insitu-server: examples/insitu/spsw-insitu-server.c examples/cli_common.c \
    examples/cli_common.h examples/cli_net.c examples/cli_net.h $(INSITU_NET_A) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(INSITU_ZMQ_CFLAGS) $(SPSW_CFLAGS) -Iexamples $(CFLAGS) -o $@ \
	  examples/insitu/spsw-insitu-server.c examples/cli_common.c examples/cli_net.c $(INSITU_LIBS)

# A test driver that declares bad (and good) decompositions.
$(BUILD)/tests/insitu-decomp: tests/insitu/decomp.c $(INSITU_NET_A) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(INSITU_ZMQ_CFLAGS) $(SPSW_CFLAGS) $(CFLAGS) -o $@ $< $(INSITU_LIBS)

# A rank whose server stops reading, over a really full queue (inproc).
$(BUILD)/tests/insitu-stall-bound: tests/insitu/stall_bound.c $(INSITU_NET_A) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(INSITU_ZMQ_CFLAGS) $(SPSW_CFLAGS) $(CFLAGS) -o $@ $< $(INSITU_LIBS)

# One rank as its own process (the tests kill one).
$(BUILD)/tests/insitu-rank: tests/insitu/rank.c $(INSITU_NET_A) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(INSITU_ZMQ_CFLAGS) $(SPSW_CFLAGS) $(CFLAGS) -o $@ $< $(INSITU_LIBS)

# The halo exchange's messages (cmocka).
ifeq ($(HAVE_CMOCKA),1)
$(BUILD)/tests/test_net_halo: tests/net/test_net_halo.c lib/net/proto.h lib/net/net.h $(NET_A) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(ZMQ_CFLAGS) $(SPSW_CFLAGS) -Ilib/net $(CFLAGS) -o $@ $< \
	  $(NET_PROG_LIBS) $$($(PKG_CONFIG) --libs cmocka)
CMOCKA_TESTS += $(BUILD)/tests/test_net_halo
endif

ALL_TARGETS += $(BUILD)/bin/spsw-insitu-server $(BUILD)/tests/insitu-decomp $(BUILD)/tests/insitu-stall-bound \
               $(BUILD)/tests/insitu-rank
INSTALL_BINS += $(BUILD)/bin/spsw-insitu-server

ifneq ($(MPICC),)
# mpicc wraps $(CC) with MPI's flags; -D_GNU_SOURCE for pwrite in the demo.
$(BUILD)/bin/spsw-grayscott: examples/insitu/grayscott.c examples/cli_common.c examples/cli_common.h \
    examples/cli_net.c examples/cli_net.h $(INSITU_NET_A) $(CORE_A)
	@mkdir -p $(dir $@)
	OMPI_CC=$(CC) $(MPICC) $(CPPFLAGS) $(INSITU_ZMQ_CFLAGS) $(filter-out -D_POSIX_C_SOURCE=200809L,$(SPSW_CFLAGS)) \
	  -Iexamples $(CFLAGS) -o $@ $< examples/cli_common.c examples/cli_net.c $(INSITU_LIBS)
ALL_TARGETS += $(BUILD)/bin/spsw-grayscott
INSTALL_BINS += $(BUILD)/bin/spsw-grayscott
INSITU_HAVE_MPI := 1
endif

MPIRUN_ROOT := OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_plm_rsh_agent=false
MPIRUN_FLAGS := --oversubscribe --allow-run-as-root --bind-to none

.PHONY: insitu-demo insitu-test
ifeq ($(INSITU_HAVE_MPI),1)
insitu-demo: $(BUILD)/bin/spsw-insitu-server $(BUILD)/bin/spsw-grayscott
	@rm -rf $(INSITU_DIR) && mkdir -p $(INSITU_DIR)
	@echo "== in situ: Gray-Scott 96^3 on $(INSITU_P) MPI ranks, rendered as it runs"
	$(BUILD)/bin/spsw-insitu-server --nodes $(INSITU_P) --connect-file $(INSITU_DIR)/connect \
	  --frames 24 --every 100 --rotate 4 --size 384x384 --elevation 25 \
	  --tf examples/insitu/grayscott.tf --range 0,0.45 --out $(INSITU_DIR)/frame%03d.png \
	  > /dev/null & srv=$$!; \
	for i in $$(seq 100); do [ -s $(INSITU_DIR)/connect ] && break; sleep 0.1; done; \
	$(MPIRUN_ROOT) timeout 600 mpirun $(MPIRUN_FLAGS) -np $(INSITU_P) $(BUILD)/bin/spsw-grayscott \
	  --connect-file $(INSITU_DIR)/connect --grid 96 --steps 2600 --every 20; rc=$$?; \
	wait $$srv; src=$$?; \
	if [ $$rc -ne 0 ] || [ $$src -ne 0 ]; then echo "insitu-demo: FAILED (simulation $$rc, server $$src)"; exit 1; fi; \
	echo "insitu-demo: $$(ls $(INSITU_DIR)/frame*.png | wc -l) frames of the evolving field in $(INSITU_DIR)/ (frame000.png ...)"
else
insitu-demo:
	@echo "insitu-demo: SKIPPED: no mpicc (Debian: apt-get install libopenmpi-dev openmpi-bin)"
endif

insitu-test: $(BUILD)/bin/spsw-insitu-server $(BUILD)/tests/insitu-decomp $(BUILD)/tests/insitu-stall-bound $(BUILD)/tests/insitu-rank \
    $(BUILD)/bin/spsw-render \
    $(if $(INSITU_HAVE_MPI),$(BUILD)/bin/spsw-grayscott)
	@echo "== in-situ tests (tests/insitu)"
	@if ! $(PYTHON) -c "import numpy, pytest" >/dev/null 2>&1; then \
	  echo "SPSW-SKIPPED-RUNNER: insitu-test: $(PYTHON) lacks numpy or pytest"; case "$$CI" in true|1) exit 1;; esac; exit 0; fi; \
	SPSW_BUILD=$(abspath $(BUILD)) SPSW_HAVE_MPI=$(INSITU_HAVE_MPI) PYTHONDONTWRITEBYTECODE=1 \
	  timeout 600 $(PYTHON) -m pytest -q -rs -p no:cacheprovider tests/insitu
RUN_TEST_HOOKS += insitu-test

else
insitu-demo:
	@echo "insitu-demo: SKIPPED: needs libzmq (HAVE_ZMQ=0)"
endif
