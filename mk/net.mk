# ZeroMQ transport: libspsw-net, spsw-server, spsw-node, their tests.
# Everything here exists only when libzmq is found (HAVE_ZMQ=1).
ifeq ($(HAVE_ZMQ),1)

ZMQ_CFLAGS  := $(shell $(PKG_CONFIG) --cflags libzmq 2>/dev/null)
ZMQ_LIBS    := $(shell $(PKG_CONFIG) --libs libzmq 2>/dev/null)

NET_SRC     := $(wildcard lib/net/*.c)
NET_OBJ     := $(NET_SRC:%.c=$(BUILD)/obj/%.o) $(COMMON_OBJ)
NET_SONAME  := libspsw-net.so.$(VERSION_MAJOR)
NET_SO      := $(BUILD)/lib/libspsw-net.so.$(VERSION)
NET_A       := $(BUILD)/lib/libspsw-net.a

$(NET_OBJ): CPPFLAGS += $(ZMQ_CFLAGS)

$(NET_SO): $(NET_OBJ) $(CORE_SO)
	@mkdir -p $(dir $@)
	$(CC) -shared -Wl,-soname,$(NET_SONAME) $(ALL_LDFLAGS) -o $@ $(NET_OBJ) \
	  -L$(BUILD)/lib -l:libspsw.so.$(VERSION) $(ZMQ_LIBS) $(LDLIBS_CORE)

$(BUILD)/lib/libspsw-net.so: $(NET_SO)
	ln -sf libspsw-net.so.$(VERSION) $(BUILD)/lib/$(NET_SONAME)
	ln -sf $(NET_SONAME) $@

$(NET_A): $(NET_OBJ)
	@mkdir -p $(dir $@)
	rm -f $@ && $(AR) rcs $@ $(NET_OBJ)

NET_PROG_LIBS = $(NET_A) $(CORE_A) $(ALL_LDFLAGS) $(ZMQ_LIBS) $(LDLIBS_CORE)

# Render nodes never link OSMesa.
CLI_NET := examples/cli_net.c examples/cli_net.h
$(BUILD)/bin/spsw-node: examples/spsw-node.c examples/cli_common.c examples/cli_common.h $(CLI_NET) $(NET_A) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(ZMQ_CFLAGS) $(SPSW_CFLAGS) $(CFLAGS) -o $@ examples/spsw-node.c examples/cli_common.c \
	  examples/cli_net.c $(NET_PROG_LIBS)

# The server warps with the GL warp when the GL layer is built.
$(BUILD)/bin/spsw-server: examples/spsw-server.c examples/cli_common.c examples/cli_common.h $(CLI_NET) $(NET_A) $(CORE_A) $(RENDER_EXTRA_DEPS)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(ZMQ_CFLAGS) $(SPSW_CFLAGS) $(RENDER_EXTRA_CFLAGS) $(CFLAGS) -o $@ \
	  examples/spsw-server.c examples/cli_common.c examples/cli_net.c $(RENDER_EXTRA_LIBS) $(NET_PROG_LIBS)

# A test helper that sends hand-made (bad) messages to a server or node.
$(BUILD)/tests/spsw-net-inject: tests/net/inject.c lib/net/proto.h $(NET_A) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(ZMQ_CFLAGS) $(SPSW_CFLAGS) -Ilib/net $(CFLAGS) -o $@ tests/net/inject.c $(NET_PROG_LIBS)

ALL_TARGETS += $(NET_SO) $(BUILD)/lib/libspsw-net.so $(NET_A) $(BUILD)/bin/spsw-node \
               $(BUILD)/bin/spsw-server $(BUILD)/tests/spsw-net-inject
INSTALL_HEADERS += include/spsw_net.h include/spsw_control.h
INSTALL_LIBS += $(NET_SO) $(BUILD)/lib/$(NET_SONAME) $(BUILD)/lib/libspsw-net.so $(NET_A)
INSTALL_BINS += $(BUILD)/bin/spsw-node $(BUILD)/bin/spsw-server

ifeq ($(HAVE_CMOCKA),1)
NET_TESTS := $(BUILD)/tests/test_net_proto $(BUILD)/tests/test_net_loop $(BUILD)/tests/test_net_fake \
  $(BUILD)/tests/test_net_mem $(BUILD)/tests/test_net_control
$(BUILD)/tests/test_net_proto: tests/net/test_net_proto.c lib/net/proto.h lib/net/net.h $(NET_A) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(ZMQ_CFLAGS) $(SPSW_CFLAGS) -Ilib/net $(CFLAGS) -o $@ $< \
	  $(NET_PROG_LIBS) $$($(PKG_CONFIG) --libs cmocka)
$(BUILD)/tests/test_net_loop: tests/net/test_net_loop.c $(NET_A) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(ZMQ_CFLAGS) $(SPSW_CFLAGS) -Ilib/net $(CFLAGS) -o $@ $< \
	  $(NET_PROG_LIBS) $$($(PKG_CONFIG) --libs cmocka)
$(BUILD)/tests/test_net_fake: tests/net/test_net_fake.c lib/net/proto.h $(NET_A) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(ZMQ_CFLAGS) $(SPSW_CFLAGS) -Ilib/net $(CFLAGS) -o $@ $< \
	  $(NET_PROG_LIBS) $$($(PKG_CONFIG) --libs cmocka)
$(BUILD)/tests/test_net_mem: tests/net/test_net_mem.c lib/net/server_internal.h lib/net/node_internal.h lib/net/net.h $(NET_A) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(ZMQ_CFLAGS) $(SPSW_CFLAGS) -Ilib/net $(CFLAGS) -o $@ $< \
	  $(NET_PROG_LIBS) $$($(PKG_CONFIG) --libs cmocka)
$(BUILD)/tests/test_net_control: tests/net/test_net_control.c lib/net/control.h lib/net/proto.h include/spsw_control.h $(NET_A) $(CORE_A)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(ZMQ_CFLAGS) $(SPSW_CFLAGS) -Ilib/net $(CFLAGS) -o $@ $< \
	  $(NET_PROG_LIBS) $$($(PKG_CONFIG) --libs cmocka)
CMOCKA_TESTS += $(NET_TESTS)
endif

# Integration tests: real spsw-server / spsw-node processes on loopback.
.PHONY: net-integration
net-integration: $(BUILD)/bin/spsw-server $(BUILD)/bin/spsw-node $(BUILD)/bin/spsw-render $(BUILD)/tests/spsw-net-inject
	SPSW_BUILD=$(abspath $(BUILD)) timeout 900 $(PYTHON) -m pytest -q -rs -p no:cacheprovider tests/integration
RUN_TEST_HOOKS += net-integration

endif

# header dependencies of the net objects (a changed net.h rebuilds them)
-include $(NET_OBJ:.o=.d)

# make soak: a bounded long run on loopback (scripts/soak.py); fails when a
# process's RSS grows beyond SOAK_RSS_MB (+ SOAK_RSS_FRACTION) after warm-up.
SOAK_NODES  ?= 8
SOAK_FRAMES ?= 600
SOAK_SIZE   ?= 256
SOAK_VOLUME ?= blobs:64
.PHONY: soak
soak: $(BUILD)/bin/spsw-server $(BUILD)/bin/spsw-node
	BUILD=$(BUILD) SOAK_NODES=$(SOAK_NODES) SOAK_FRAMES=$(SOAK_FRAMES) SOAK_SIZE=$(SOAK_SIZE) \
	  SOAK_VOLUME=$(SOAK_VOLUME) $(PYTHON) scripts/soak.py
