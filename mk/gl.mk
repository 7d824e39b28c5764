# mk/gl.mk — the GL warp layer (lib/gl -> libspsw-gl, OSMesa; server side only).
# Included by the top-level Makefile.  Everything here is guarded by
# HAVE_OSMESA (forced to 0 under `make asan`), so the tree builds without it.

ifeq ($(HAVE_OSMESA),1)

OSMESA_CFLAGS := $(shell $(PKG_CONFIG) --cflags osmesa)
OSMESA_LIBS   := $(shell $(PKG_CONFIG) --libs osmesa)
# libspsw-gl loads OSMesa itself (dlopen) when a GL warp is created: nothing
# links it, so a program that warps on the CPU never maps it (glwarp.c)
GL_LOAD_LIBS  := -ldl

GL_SRC    := $(wildcard lib/gl/*.c)
GL_OBJ    := $(GL_SRC:%.c=$(BUILD)/obj/%.o) $(COMMON_OBJ)
GL_A      := $(BUILD)/lib/libspsw-gl.a
GL_SONAME := libspsw-gl.so.$(VERSION_MAJOR)
GL_SO     := $(BUILD)/lib/libspsw-gl.so.$(VERSION)

$(GL_OBJ): CPPFLAGS += $(OSMESA_CFLAGS)

$(GL_A): $(GL_OBJ)
	@mkdir -p $(dir $@)
	rm -f $@ && $(AR) rcs $@ $(GL_OBJ)

$(GL_SO): $(GL_OBJ) $(BUILD)/lib/libspsw.so
	@mkdir -p $(dir $@)
	$(CC) -shared -Wl,-soname,$(GL_SONAME) $(ALL_LDFLAGS) -o $@ $(GL_OBJ) \
	  -L$(BUILD)/lib -lspsw $(GL_LOAD_LIBS) $(LDLIBS_CORE)

$(BUILD)/lib/libspsw-gl.so: $(GL_SO)
	ln -sf libspsw-gl.so.$(VERSION) $(BUILD)/lib/$(GL_SONAME)
	ln -sf $(GL_SONAME) $@

ALL_TARGETS     += $(GL_A) $(GL_SO) $(BUILD)/lib/libspsw-gl.so
INSTALL_HEADERS += include/spsw_gl.h
INSTALL_LIBS    += $(GL_A) $(GL_SO) $(BUILD)/lib/$(GL_SONAME) $(BUILD)/lib/libspsw-gl.so

# spsw-render --warp gl|cpu (the rule is in the top-level Makefile).
RENDER_EXTRA_DEPS   := $(GL_A)
RENDER_EXTRA_CFLAGS := -DSPSW_HAVE_GL
RENDER_EXTRA_LIBS   := $(GL_A) $(GL_LOAD_LIBS)

# cmocka suites: tests/gl/test_*.c, each one binary, headless (OSMesa needs no X).
ifeq ($(HAVE_CMOCKA),1)
GL_TESTS := $(patsubst tests/gl/%.c,$(BUILD)/tests/gl/%,$(wildcard tests/gl/test_*.c))
$(GL_TESTS): $(BUILD)/tests/gl/%: tests/gl/%.c $(wildcard tests/gl/*.h) tests/testdata.h $(GL_A) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(PROG_CFLAGS) $(OSMESA_CFLAGS) -Itests/gl $(CFLAGS) -o $@ $< $(GL_A) $(CORE_A) \
	  $(ALL_LDFLAGS) $$($(PKG_CONFIG) --libs cmocka) $(GL_LOAD_LIBS) $(LDLIBS_CORE)
CMOCKA_TESTS += $(GL_TESTS)
endif

# End to end: spsw-render --warp gl against --warp cpu, and the fallback
# message when the GL cannot do the warp (run by `make test`).
.PHONY: gl-render-check
gl-render-check: $(BUILD)/bin/spsw-render
	@echo "== gl-render-check"
	@timeout 600 $(PYTHON) tests/gl/render_compare.py $(BUILD)
RUN_TEST_HOOKS += gl-render-check

-include $(GL_OBJ:.o=.d)

endif
