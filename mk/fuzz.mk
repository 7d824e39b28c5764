# mk/fuzz.mk — libFuzzer targets (tests/fuzz/, docs/QUALITY.md "Fuzzing").
#
#   make fuzz FUZZ_SECONDS=N   build every target with clang
#                              -fsanitize=fuzzer,address,undefined into
#                              $(BUILD)/fuzz/ and run each N seconds (one at a
#                              time), new inputs into $(BUILD)/fuzz/work/T,
#                              crashes into $(BUILD)/fuzz/crash/T/
#   make fuzz-replay           the same target code built with $(CC) and
#                              tests/fuzz/replay.c, run over the checked-in
#                              corpus and reproducers of each target
#
# The replay binaries are appended to CMOCKA_TESTS, so `make test` runs them
# (each prints "fuzz-T: N passed, M failed", counted in the totals) and
# `make asan` runs them under ASan + UBSan; no clang needed for either.
# Targets whose code needs lib/net/proto.c (the codec, the in-situ payloads,
# factor on decoded FRAMEs) exist only with libzmq's headers (HAVE_ZMQ=1).

FUZZ_SECONDS ?= 60
# per target: FUZZ_SECONDS_<target>=N overrides FUZZ_SECONDS for that one
# The readers take paths: their inputs go to a file under FUZZ_TMPDIR
# (tmpfs when there is one: ten times the executions of a disk).
FUZZ_TMPDIR  ?= $(shell test -d /dev/shm -a -w /dev/shm && echo /dev/shm || echo /tmp)
FUZZ_CC      ?= clang
FUZZ_DIR     := $(BUILD)/fuzz
FUZZ_SAN     := -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer

# target -> source and flags
FUZZ_CORE_TARGETS := read_raw read_den read_nrrd read_nifti read_vti tf tf_preset sparse
FUZZ_PROTO_MSGS   := msg register assign block tf frame image done error retarget partial load halo_plan halo swap_plan swap_image
FUZZ_NET_TARGETS  := $(addprefix proto_,$(FUZZ_PROTO_MSGS)) insitu_step factor control
FUZZ_TARGETS      := $(FUZZ_CORE_TARGETS)
ifeq ($(HAVE_ZMQ),1)
FUZZ_TARGETS      += $(FUZZ_NET_TARGETS)
FUZZ_ZMQ_CFLAGS   := $(shell $(PKG_CONFIG) --cflags libzmq 2>/dev/null)
endif

fuzz_src = $(if $(filter tf_preset,$(1)),tests/fuzz/fuzz_tf_preset.c,$(if $(filter sparse,$(1)),tests/fuzz/fuzz_sparse.c,$(call fuzz_src_,$(1))))
fuzz_src_ = $(if $(filter read_%,$(1)),tests/fuzz/fuzz_read.c,$(if $(filter proto_%,$(1)),tests/fuzz/fuzz_proto.c lib/net/proto.c,$(if $(filter insitu_step,$(1)),tests/fuzz/fuzz_step.c lib/net/proto.c,$(if $(filter factor,$(1)),tests/fuzz/fuzz_factor.c lib/net/proto.c,$(if $(filter control,$(1)),tests/fuzz/fuzz_control.c lib/net/control_codec.c lib/net/proto.c,tests/fuzz/fuzz_tf.c)))))
fuzz_def = $(if $(filter read_raw,$(1)),-DFUZZ_RAW,$(if $(filter read_den,$(1)),-DFUZZ_EXT='".den"',$(if $(filter read_nrrd,$(1)),-DFUZZ_EXT='".nrrd"',$(if $(filter read_nifti,$(1)),-DFUZZ_EXT='".nii"',$(if $(filter read_vti,$(1)),-DFUZZ_EXT='".vti"',$(if $(filter proto_%,$(1)),-DFUZZ_MSG=$(patsubst proto_%,%,$(1)),))))))
fuzz_dict = $(wildcard tests/fuzz/dict/$(1).dict)
FUZZ_CFLAGS := -std=c11 -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE -Iinclude -Ilib/net -Itests/fuzz $(FUZZ_ZMQ_CFLAGS)
FUZZ_DEPS := $(wildcard tests/fuzz/*.c tests/fuzz/*.h) lib/net/proto.c lib/net/proto.h lib/net/control_codec.c \
  lib/net/control.h include/spsw_control.h

# ------------------------------------------------------------ replay (any CC)
FUZZ_REPLAY := $(addprefix $(BUILD)/tests/fuzz-replay-,$(FUZZ_TARGETS))
$(BUILD)/tests/fuzz-replay-%: $(FUZZ_DEPS) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(SPSW_CFLAGS) $(FUZZ_CFLAGS) $(call fuzz_def,$*) \
	  -DFUZZ_REPLAY_NAME='"$*"' -DFUZZ_REPLAY_DIRS='"$(CURDIR)/tests/fuzz/corpus/$*:$(CURDIR)/tests/fuzz/repro/$*"' \
	  $(CFLAGS) -o $@ tests/fuzz/replay.c $(call fuzz_src,$*) $(CORE_A) $(ALL_LDFLAGS) $(LDLIBS_CORE)
CMOCKA_TESTS += $(FUZZ_REPLAY)

.PHONY: fuzz fuzz-build fuzz-replay
fuzz-replay: $(FUZZ_REPLAY)
	@for t in $(FUZZ_REPLAY); do $$t || exit 1; done

# ------------------------------------------------------------ libFuzzer (clang)
FUZZ_CORE_SRC := $(wildcard lib/core/*.c lib/common/*.c)
FUZZ_CORE_OBJ := $(FUZZ_CORE_SRC:%.c=$(FUZZ_DIR)/obj/%.o)
FUZZ_LIB      := $(FUZZ_DIR)/libspsw-fuzz.a
FUZZ_ZLIB_DEF := $(if $(filter 1,$(HAVE_ZLIB)),-DSPSW_HAVE_ZLIB)
FUZZ_BINS     := $(addprefix $(FUZZ_DIR)/bin/,$(FUZZ_TARGETS))

$(FUZZ_DIR)/obj/%.o: %.c
	@mkdir -p $(dir $@)
	$(FUZZ_CC) $(FUZZ_CFLAGS) $(FUZZ_ZLIB_DEF) -DSPSW_BUILDING -O1 -g -fsanitize=fuzzer-no-link $(FUZZ_SAN) \
	  -MMD -MP -c $< -o $@

$(FUZZ_LIB): $(FUZZ_CORE_OBJ)
	rm -f $@ && $(AR) rcs $@ $(FUZZ_CORE_OBJ)

$(FUZZ_DIR)/bin/%: $(FUZZ_DEPS) $(FUZZ_LIB)
	@mkdir -p $(dir $@)
	$(FUZZ_CC) $(FUZZ_CFLAGS) $(call fuzz_def,$*) -O1 -g -fsanitize=fuzzer $(FUZZ_SAN) -o $@ \
	  $(call fuzz_src,$*) $(FUZZ_LIB) -lm -pthread $(if $(filter 1,$(HAVE_ZLIB)),-lz)

fuzz-build: $(FUZZ_BINS)

# Each target FUZZ_SECONDS seconds, one after the other; a summary line per
# target ("fuzz T: N runs in S s, ok|FAILED"), all of them in
# $(FUZZ_DIR)/summary.txt; exit 1 when any target found something.
fuzz:
	@command -v $(FUZZ_CC) >/dev/null 2>&1 || { echo "fuzz: $(FUZZ_CC) not found (Debian: apt-get install clang)"; exit 1; }
	@$(MAKE) --no-print-directory fuzz-build
	@rm -f $(FUZZ_DIR)/summary.txt; fail=0; \
	for ts in $(foreach t,$(FUZZ_TARGETS),$(t):$(or $(FUZZ_SECONDS_$(t)),$(FUZZ_SECONDS))); do \
	  t=$${ts%%:*}; secs=$${ts#*:}; \
	  mkdir -p $(FUZZ_DIR)/work/$$t $(FUZZ_DIR)/crash/$$t; \
	  d=tests/fuzz/dict/$$t.dict; dict=""; [ -f "$$d" ] && dict="-dict=$$d"; \
	  TMPDIR=$(FUZZ_TMPDIR) ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=1 \
	  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
	  $(FUZZ_DIR)/bin/$$t -max_total_time=$$secs -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=512 \
	    -max_len=65536 -print_final_stats=1 $$dict -artifact_prefix=$(FUZZ_DIR)/crash/$$t/ \
	    $(FUZZ_DIR)/work/$$t tests/fuzz/corpus/$$t > $(FUZZ_DIR)/$$t.log 2>&1; rc=$$?; \
	  runs=$$(sed -n 's/^stat::number_of_executed_units: *//p' $(FUZZ_DIR)/$$t.log | tail -n 1); \
	  took=$$(sed -n 's/^Done [0-9]* runs in \([0-9]*\) second.*/\1/p' $(FUZZ_DIR)/$$t.log | tail -n 1); \
	  if [ $$rc -eq 0 ]; then st=ok; else st="FAILED (see $(FUZZ_DIR)/$$t.log)"; fail=1; fi; \
	  echo "fuzz $$t: $${runs:-?} runs in $${took:-?} s, $$st" | tee -a $(FUZZ_DIR)/summary.txt; \
	done; exit $$fail

-include $(FUZZ_CORE_OBJ:.o=.d)

# The codec seeds are written by the encoders themselves (the file-format
# seeds and the reproducers are small hand-made files, checked in as they are).
.PHONY: fuzz-seeds
fuzz-seeds: $(CORE_A)
	@mkdir -p $(BUILD)/fuzz
	$(CC) $(CPPFLAGS) $(SPSW_CFLAGS) $(FUZZ_CFLAGS) $(CFLAGS) -o $(BUILD)/fuzz/mkseeds tests/fuzz/mkseeds.c \
	  lib/net/proto.c $(CORE_A) $(ALL_LDFLAGS) $(LDLIBS_CORE)
	$(BUILD)/fuzz/mkseeds tests/fuzz/corpus tests/fuzz/repro
	$(PYTHON) tests/fuzz/mkseeds.py tests/fuzz/corpus tests/fuzz/repro
