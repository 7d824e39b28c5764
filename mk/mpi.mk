# mk/mpi.mk — spsw-mpi-render (examples/mpi/): the pipeline on MPI ranks
# alone, compositing by the core's schedule with sparse images over MPI (no
# ZeroMQ); its test (tests/mpi/) against spsw-render --parts N.  Needs
# mpicc; without it both are skipped with a note.

MPICC ?= $(shell command -v mpicc 2>/dev/null)
MPI_NP ?= 4

ifneq ($(MPICC),)
$(BUILD)/bin/spsw-mpi-render: examples/mpi/spsw-mpi-render.c examples/cli_common.c examples/cli_common.h $(CORE_A)
	@mkdir -p $(dir $@)
	OMPI_CC=$(CC) $(MPICC) $(CPPFLAGS) $(PROG_CFLAGS) -Iexamples $(CFLAGS) -o $@ \
	  examples/mpi/spsw-mpi-render.c examples/cli_common.c $(CORE_A) $(ALL_LDFLAGS) $(LDLIBS_CORE)
ALL_TARGETS += $(BUILD)/bin/spsw-mpi-render
INSTALL_BINS += $(BUILD)/bin/spsw-mpi-render
MPI_HAVE := 1
endif

.PHONY: mpi-test
mpi-test: $(if $(MPI_HAVE),$(BUILD)/bin/spsw-mpi-render) $(BUILD)/bin/spsw-render
	@echo "== MPI compositing tests (tests/mpi)"
	@if [ -z "$(MPI_HAVE)" ]; then echo "SPSW-SKIPPED-RUNNER: mpi-test: no mpicc (Debian: apt-get install libopenmpi-dev openmpi-bin)"; \
	  case "$$CI" in true|1) exit 1;; esac; exit 0; fi; \
	if ! $(PYTHON) -c "import numpy, pytest" >/dev/null 2>&1; then \
	  echo "SPSW-SKIPPED-RUNNER: mpi-test: $(PYTHON) lacks numpy or pytest"; case "$$CI" in true|1) exit 1;; esac; exit 0; fi; \
	SPSW_BUILD=$(abspath $(BUILD)) PYTHONDONTWRITEBYTECODE=1 \
	  timeout 600 $(PYTHON) -m pytest -q -rs -p no:cacheprovider tests/mpi
RUN_TEST_HOOKS += mpi-test
