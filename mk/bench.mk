# Benchmarks (issue 8): `make bench` (full run, well under 30 minutes on 2
# cores), `make bench-quick` (smoke run), `make bench-smoke` (the test hook:
# a tiny run whose records are checked).  Nothing here is built by `make`.
#
#   build/bin/spsw-bench          Fig. 8 / Fig. 9 in one process (core; libzmq
#                                 for the loopback transfers when found)
#   build/bin/spsw-bench-volpack  spsw vs VolPack (links -lvolpack, only here)
#   build/bin/spsw-bench-rsswrap  stands in for spsw-node under spsw-server
#                                 --spawn and records the real node's peak RSS
#   bench/run.py                  the driver: runs them (and spsw-server with
#                                 real spsw-node processes), writes
#                                 build/bench/results.{json,md} and PNG plots
#   bench/bigdata.py              its start-up and read-path memory tables
#                                 (spsw-synth's files, push vs read)
#
# `make bench-large` (issue 20's targets: a 1 GiB and an 8 GiB sparse file
# written by spsw-synth into build/bench-large/work and removed after their
# runs; an hour or more on 2 cores) is never part of `make bench` or `make test`.

HAVE_VOLPACK ?= $(shell test -f /usr/include/volpack.h && echo 1 || echo 0)

BENCH_COMMON := bench/common.c
BENCH_DEPS   := bench/common.c bench/common.h $(CORE_A)
BENCH_CFLAGS := $(SPSW_CFLAGS) -Ibench
BENCH_LIBS   := $(CORE_A) $(ALL_LDFLAGS) $(LDLIBS_CORE)
ifeq ($(HAVE_ZMQ),1)
BENCH_ZMQ_CFLAGS := -DBENCH_HAVE_ZMQ $(shell $(PKG_CONFIG) --cflags libzmq 2>/dev/null)
BENCH_ZMQ_LIBS   := $(shell $(PKG_CONFIG) --libs libzmq 2>/dev/null)
endif

$(BUILD)/bin/spsw-bench: bench/spsw-bench.c $(BENCH_DEPS)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(BENCH_CFLAGS) $(BENCH_ZMQ_CFLAGS) $(CFLAGS) -o $@ bench/spsw-bench.c $(BENCH_COMMON) \
	  $(BENCH_ZMQ_LIBS) $(BENCH_LIBS)

$(BUILD)/bin/spsw-bench-rsswrap: bench/rss-wrap.c
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(SPSW_CFLAGS) $(CFLAGS) -o $@ bench/rss-wrap.c $(ALL_LDFLAGS)

BENCH_BINS := $(BUILD)/bin/spsw-bench $(BUILD)/bin/spsw-bench-rsswrap $(BUILD)/bin/spsw-synth
ifeq ($(HAVE_VOLPACK),1)
$(BUILD)/bin/spsw-bench-volpack: bench/bench-volpack.c $(BENCH_DEPS)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(BENCH_CFLAGS) $(CFLAGS) -Wno-strict-prototypes -o $@ bench/bench-volpack.c $(BENCH_COMMON) \
	  -lvolpack $(BENCH_LIBS)
BENCH_BINS += $(BUILD)/bin/spsw-bench-volpack
endif

# The multi-process figures need spsw-server and spsw-node (mk/net.mk); they
# are built when the transport layer is there.
ifeq ($(HAVE_ZMQ),1)
ifneq ($(wildcard lib/net/*.c examples/spsw-server.c),)
BENCH_NET_BINS := $(BUILD)/bin/spsw-server $(BUILD)/bin/spsw-node
endif
endif

BENCH_RUN = $(PYTHON) bench/run.py --build $(BUILD)

.PHONY: bench bench-quick bench-smoke bench-bins bench-large
bench-bins: $(BENCH_BINS) $(BENCH_NET_BINS)

bench: setup
	@$(MAKE) --no-print-directory bench-bins
	$(BENCH_RUN)

bench-quick: setup
	@$(MAKE) --no-print-directory bench-bins
	$(BENCH_RUN) --quick

bench-large: setup
	@$(MAKE) --no-print-directory bench-bins
	$(BENCH_RUN) --large --out $(BUILD)/bench-large

# The test hook: a seconds-long run into build/bench-smoke, then a check of
# every record (fields, units, min <= median <= max, repeats) and of the
# tables; no plots, no timing thresholds.
bench-smoke: $(BENCH_BINS)
	timeout 300 $(BENCH_RUN) --smoke --out $(BUILD)/bench-smoke
RUN_TEST_HOOKS += bench-smoke
