/* The spsw server's start-up: registration, the partition (the server's
 * own, or built from the boxes the nodes declare), ASSIGN with each node's
 * compositing schedule (computed by the core), the blocks, READY. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "server_internal.h"


/* Handle a REGISTER during start-up. */
static void on_register(spsw_server_t *s, spsw__rx_t *rx, const char *from)
{
    spsw__msg_register_t m;
    if (spsw__srv_find_node(s, rx->id, rx->idlen) >= 0) {
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "already registered");
        return;
    }
    if (s->nreg >= s->nnodes) {
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "all nodes already registered");
        spsw__srv_refuse(s, rx, "all node slots of this server are taken");
        return;
    }
    if (rx->idlen > sizeof s->nodes[0].id || spsw__dec_register(rx->payload, rx->plen, &m) != 0) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "bad REGISTER");
        return;
    }
    if (((m.flags & SPSW__REG_INSITU) != 0) != (s->declared != 0)) {
        const char *why = s->declared ? "this server is in situ: nodes must declare their block "
                                      "(spsw_node_create_insitu)"
                                    : "this server sends the volume (file mode): in-situ nodes are refused";
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, why);
        spsw__srv_refuse(s, rx, why);
        return;
    }
    if (!spsw__srv_endpoint_ok(s, rx, from, m.endpoint)) return;
    snode_t *nd = &s->nodes[s->nreg];
    memcpy(nd->id, rx->id, rx->idlen);
    nd->idlen = rx->idlen;
    nd->pid = (long)m.pid;
    snprintf(nd->host, sizeof nd->host, "%s", m.host);
    snprintf(nd->endpoint, sizeof nd->endpoint, "%s", m.endpoint);
    nd->declared = (m.flags & SPSW__REG_INSITU) != 0;
    nd->decl = m;
    s->nreg++;
    char nm[400];
    spsw__log(&s->net, SPSW_LOG_INFO, "registered %s (%d of %d)", spsw__srv_node_name(s, s->nreg - 1, nm, sizeof nm),
              s->nreg, s->nnodes);
}
int spsw__srv_build_assign(spsw_server_t *s, int i, spsw__msg_assign_t *a)
{
    memset(a, 0, sizeof *a);
    a->index = i;
    a->nnodes = s->nnodes;
    for (int d = 0; d < 3; d++) {
        a->domain[d] = s->domain[d];
        a->spacing[d] = s->spacing[d];
    }
    int rc = spsw_partition_box(s->part, i, &a->owned, &a->ghost);
    if (rc) return rc;
    if (s->declared) {
        a->dtype = 0;
        a->block_bytes = 0;
    } else {
        spsw_volume_desc_t vd;
        if (s->volume) spsw_volume_get_desc(s->volume, &vd);
        else vd.dtype = (spsw_dtype_t)s->file_dtype; /* distribution by file */
        a->dtype = (uint8_t)vd.dtype;
        uint64_t bytes = spsw_dtype_size(vd.dtype);
        for (int d = 0; d < 3; d++) bytes *= (uint64_t)(a->ghost.hi[d] - a->ghost.lo[d]);
        a->block_bytes = bytes;
    }
    a->kdnodes = s->kdn;
    a->session = s->session;
    /* the core computes the schedule; ASSIGN carries it */
    spsw_schedule_t sc;
    rc = spsw_partition_schedule(s->part, i, &sc);
    if (rc) return rc;
    if (sc.nmerge > SPSW__MAX_MERGES) return SPSW_ERANGE;
    a->leaf = sc.leaf;
    a->target = sc.target;
    a->target_kdnode = sc.target_kdnode;
    rc = spsw_partition_subtree_box(s->part, sc.target_kdnode, &a->target_box);
    if (rc < 0) return rc;
    a->nmerge = (uint32_t)sc.nmerge;
    for (int m = 0; m < sc.nmerge; m++) {
        a->merge[m].kdnode = sc.merge[m].kdnode;
        a->merge[m].child = sc.merge[m].child;
        a->merge[m].from = sc.merge[m].from;
    }
    if (a->target >= 0)
        snprintf(a->target_endpoint, sizeof a->target_endpoint, "%s", s->nodes[a->target].endpoint);
    s->nodes[i].owned = a->owned;
    s->nodes[i].ghost = a->ghost;
    s->nodes[i].leaf = a->leaf;
    s->nodes[i].target = a->target;
    return 0;
}
/* Start-up's handler of a registered node's message: READY, ERROR, or a drop. */
typedef struct {
    int nready;
} start_t;

static int start_msg(spsw_server_t *s, spsw__rx_t *rx, int i, const char *from, void *ctx)
{
    start_t *st = ctx;
    if (rx->hdr.type == SPSW__MSG_READY && spsw__dec_empty(rx->payload, rx->plen) == 0 && !s->nodes[i].ready) {
        if (s->nodes[i].loading)
            spsw__log(&s->net, SPSW_LOG_DEBUG, "node %d read its block from the file", i);
        s->nodes[i].loading = 0;
        s->nodes[i].ready = 1;
        st->nready++;
        spsw__log(&s->net, SPSW_LOG_DEBUG, "node %d ready", i);
        return 0;
    }
    if (rx->hdr.type == SPSW__MSG_ERROR) {
        int32_t code;
        char msg[SPSW__STR_MAX + 1];
        if (spsw__dec_error(rx->payload, rx->plen, &code, msg, sizeof msg) == 0) {
            char nm[400];
            spsw__srv_node_name(s, i, nm, sizeof nm);
            if (s->nodes[i].loading && s->distribute == SPSW_DISTRIBUTE_AUTO) {
                s->nodes[i].loading = 0;
                s->nodes[i].want_push = 1;
                spsw__log(&s->net, SPSW_LOG_WARN, "%s cannot read its block from the file (%s): pushing it", nm, msg);
                return 0;
            }
            if (s->nodes[i].loading) {
                snprintf(s->node_failed, sizeof s->node_failed, "%s cannot read its block from %s (--distribute "
                         "read): %s (%s)", nm, s->vpath, msg, spsw_errname(code));
                return 0;
            }
            snprintf(s->node_failed, sizeof s->node_failed, "%s failed: %s (%s)", nm, msg, spsw_errname(code));
            return 0;
        }
    }
    spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "during start-up");
    return 0;
}

static int all_registered(spsw_server_t *s, void *ctx)
{
    (void)ctx;
    return s->nreg >= s->nnodes;
}

static int all_ready(spsw_server_t *s, void *ctx)
{
    const start_t *st = ctx;
    if (st->nready >= s->nnodes || s->node_failed[0]) return 1;
    for (int i = 0; i < s->nnodes; i++)
        if (s->nodes[i].want_push) return 1; /* a block to push first */
    return 0;
}

static int box_cmp(const void *pa, const void *pb)
{
    const snode_t *a = pa, *b = pb;
    for (int d = 2; d >= 0; d--)
        if (a->decl.owned.lo[d] != b->decl.owned.lo[d]) return a->decl.owned.lo[d] < b->decl.owned.lo[d] ? -1 : 1;
    return 0;
}
static const char *box_str(const spsw_box_t *b, char *buf, size_t cap)
{
    snprintf(buf, cap, "[%d,%d)x[%d,%d)x[%d,%d)", b->lo[0], b->hi[0], b->lo[1], b->hi[1], b->lo[2], b->hi[2]);
    return buf;
}
/* Tell every registered node that start-up failed (they exit at once). */
static void refuse_all(spsw_server_t *s)
{
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
    spsw__enc_error(&w, 0, SPSW__SENDER_SERVER, SPSW_EDECOMP, s->errmsg);
    for (int i = 0; i < s->nreg && !w.err; i++)
        s->tp.send(&s->tp, s->nodes[i].id, s->nodes[i].idlen, w.p, w.len, spsw__now_ms() + 100);
    spsw__wbuf_free(&w);
}
/* Declared boxes (in-situ ranks): build the tree from them, check the
 * domain and that each array holds its box's ghost range. */
static int declared_partition(spsw_server_t *s)
{
    char nm[400], nm2[400], b1[96];
    qsort(s->nodes, (size_t)s->nnodes, sizeof(snode_t), box_cmp);
    const spsw__msg_register_t *d0 = &s->nodes[0].decl;
    for (int i = 1; i < s->nnodes; i++) {
        const spsw__msg_register_t *d = &s->nodes[i].decl;
        if (memcmp(d->domain, d0->domain, sizeof d->domain) != 0 || d->dtype != d0->dtype)
            return spsw__srv_fail(s, SPSW_EDECOMP, "in-situ decomposition refused: %s declares a %dx%dx%d domain of dtype %d, "
                        "%s a %dx%dx%d domain of dtype %d", spsw__srv_node_name(s, i, nm, sizeof nm), d->domain[0],
                        d->domain[1], d->domain[2], d->dtype, spsw__srv_node_name(s, 0, nm2, sizeof nm2), d0->domain[0],
                        d0->domain[1], d0->domain[2], d0->dtype);
        for (int k = 0; k < 3; k++)
            if (d->spacing[k] != d0->spacing[k])
                return spsw__srv_fail(s, SPSW_EDECOMP, "in-situ decomposition refused: %s and %s declare different spacings",
                            spsw__srv_node_name(s, i, nm, sizeof nm), spsw__srv_node_name(s, 0, nm2, sizeof nm2));
    }
    for (int k = 0; k < 3; k++) {
        s->domain[k] = d0->domain[k];
        s->spacing[k] = d0->spacing[k];
    }
    spsw_box_t *boxes = spsw__srv_alloc(s, sizeof(spsw_box_t) * (size_t)s->nnodes);
    if (!boxes) return spsw__srv_fail(s, SPSW_ENOMEM, "out of memory");
    for (int i = 0; i < s->nnodes; i++) boxes[i] = s->nodes[i].decl.owned;
    char perr[512] = "";
    int rc = spsw_partition_from_boxes(&s->part, s->domain, boxes, s->nnodes, spsw__alloc_or_null(&s->alloc),
                                       perr, sizeof perr);
    spsw__srv_free(s, boxes);
    if (rc) {
        /* the core names boxes by index: give the node of each box */
        char map[600] = "";
        size_t k = 0;
        for (int i = 0; i < s->nnodes && k + 80 < sizeof map; i++) {
            char rk[24] = "";
            if (s->nodes[i].decl.flags & SPSW__REG_RANK) snprintf(rk, sizeof rk, "rank %d = ", (int)s->nodes[i].decl.user_rank);
            int wr = snprintf(map + k, sizeof map - k, "%sbox %d = %snode %d (pid %ld) %s", i ? "; " : "", i, rk, i,
                              s->nodes[i].pid, box_str(&s->nodes[i].decl.owned, b1, sizeof b1));
            if (wr > 0) k += (size_t)wr;
        }
        return spsw__srv_fail(s, SPSW_EDECOMP, "in-situ decomposition refused: %s [%s]", perr[0] ? perr : spsw_strerror(rc),
                    map);
    }
    /* each array holds its ghost range, or the ranks exchange what it lacks (halo_net.c) */
    rc = spsw__srv_halo_check(s);
    if (rc) return rc;
    return 0;
}
/* Step 1: wait until every node has registered. */
static int register_all(spsw_server_t *s, double deadline, start_t *st)
{
    const spsw__srv_phase_t ph = {"during start-up", on_register, start_msg, all_registered, st};
    int rc = spsw__srv_pump(s, deadline, &ph);
    if (rc < 0) return rc;
    if (rc == 0)
        return spsw__srv_fail(s, SPSW_ETIMEOUT, "only %d of %d nodes registered within %d ms", s->nreg, s->nnodes,
                              s->startup_timeout_ms);
    return 0;
}

/* Step 2: the partition, and each node's ASSIGN (box, ghost box, schedule). */
static int assign_all(spsw_server_t *s, double deadline)
{
    int rc;
    if (s->declared) {
        rc = declared_partition(s);
        if (rc) {
            refuse_all(s);
            return rc;
        }
    } else {
        rc = spsw_partition_create(&s->part, s->domain, s->nnodes, spsw__alloc_or_null(&s->alloc));
        if (rc)
            return spsw__srv_fail(s, rc, "cannot partition %dx%dx%d into %d boxes: %s", s->domain[0], s->domain[1],
                                  s->domain[2], s->nnodes, spsw_strerror(rc));
    }
    s->kdn = spsw_partition_node_count(s->part);
    s->front = spsw__srv_alloc(s, (size_t)s->kdn);
    if (!s->front) return spsw__srv_fail(s, SPSW_ENOMEM, "out of memory");
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
    for (int i = 0; i < s->nnodes && rc == 0; i++) {
        spsw__msg_assign_t a;
        rc = spsw__srv_build_assign(s, i, &a);
        if (rc) {
            spsw__srv_fail(s, rc, "cannot build the compositing schedule of node %d", i);
            break;
        }
        w.len = 0;
        spsw__enc_assign(&w, &a);
        if (w.err) {
            rc = spsw__srv_fail(s, w.err, "cannot encode ASSIGN");
            break;
        }
        rc = spsw__srv_send_to(s, i, w.p, w.len, deadline);
        spsw__log(&s->net, SPSW_LOG_DEBUG, "node %d: box [%d,%d)x[%d,%d)x[%d,%d), %u merges, sends to %d", i,
                  a.owned.lo[0], a.owned.hi[0], a.owned.lo[1], a.owned.hi[1], a.owned.lo[2], a.owned.hi[2],
                  (unsigned)a.nmerge, a.target);
    }
    spsw__wbuf_free(&w);
    if (rc == 0) rc = spsw__srv_swap_plans(s, deadline); /* SWAP_PLANs, after the ASSIGNs */
    if (rc == 0 && s->declared) rc = spsw__srv_halo_send(s, deadline); /* HALO_PLANs, after the ASSIGNs */
    return rc;
}

/* Every node's binary-swap schedule (the core's), each sent as SWAP_PLAN
 * with its partners' endpoints.  A partition the core cannot swap on (a
 * declared one that is not balanced) leaves s->swap_ok 0: frames use the
 * tree. */
int spsw__srv_swap_plans(spsw_server_t *s, double deadline)
{
    s->swap_ok = 0;
    if (!s->swap) s->swap = spsw__srv_alloc(s, (size_t)s->nnodes * sizeof *s->swap);
    if (!s->piece_got) s->piece_got = spsw__srv_alloc(s, (size_t)s->nnodes);
    if (!s->swap || !s->piece_got) return spsw__srv_fail(s, SPSW_ENOMEM, "out of memory");
    if (s->nnodes < 2) return 0; /* one node: nothing to swap, no plan */
    spsw_box_t whole;
    int rc = spsw_partition_subtree_box(s->part, 0, &whole);
    for (int i = 0; i < s->nnodes && rc == 0; i++) {
        rc = spsw_partition_swap_schedule(s->part, i, &s->swap[i]);
        if (rc == 0 && s->swap[i].nrounds > SPSW__SWAP_MAX_ROUNDS) rc = SPSW_ERANGE;
    }
    if (rc) {
        spsw__log(&s->net, SPSW_LOG_INFO, "binary swap unavailable on this partition (%s): frames use the tree",
                  spsw_strerror(rc));
        return 0;
    }
    spsw__msg_swap_plan_t *m = spsw__srv_alloc(s, sizeof *m);
    if (!m) return spsw__srv_fail(s, SPSW_ENOMEM, "out of memory");
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
    for (int i = 0; i < s->nnodes && rc == 0; i++) {
        const spsw_swap_schedule_t *sc = &s->swap[i];
        memset(m, 0, sizeof *m);
        m->session = s->session;
        m->fold_to = sc->fold_to;
        m->fold_from = sc->fold_from;
        m->fold_kdnode = sc->fold_kdnode;
        m->whole = whole;
        if (sc->fold_to >= 0) snprintf(m->fold_endpoint, sizeof m->fold_endpoint, "%s", s->nodes[sc->fold_to].endpoint);
        m->nrounds = (uint32_t)sc->nrounds;
        for (int r = 0; r < sc->nrounds; r++) {
            m->round[r].kdnode = sc->round[r].kdnode;
            m->round[r].partner = sc->round[r].partner;
            m->round[r].keep = (uint8_t)sc->round[r].keep;
            snprintf(m->round[r].endpoint, sizeof m->round[r].endpoint, "%s", s->nodes[sc->round[r].partner].endpoint);
        }
        w.len = 0;
        spsw__enc_swap_plan(&w, m);
        rc = w.err ? spsw__srv_fail(s, w.err, "cannot encode SWAP_PLAN") : spsw__srv_send_to(s, i, w.p, w.len, deadline);
    }
    spsw__wbuf_free(&w);
    spsw__srv_free(s, m);
    if (rc == 0) s->swap_ok = 1;
    return rc;
}

int spsw__srv_send_block(spsw_server_t *s, int i, const uint8_t *blk, size_t bytes, double deadline,
                         const spsw__srv_phase_t *drain, spsw__wbuf_t *w)
{
    const size_t chunk = s->net.lim.chunk_bytes;
    int rc = 0;
    for (size_t off = 0; off < bytes && rc == 0; off += chunk) {
        size_t n = bytes - off < chunk ? bytes - off : chunk;
        w->len = 0;
        spsw__msg_begin(w, SPSW__MSG_BLOCK, 0, SPSW__SENDER_SERVER);
        spsw__put_u64(w, off);
        spsw__put_u64(w, bytes);
        spsw__put_bytes(w, blk + off, n);
        spsw__msg_finish(w);
        if (w->err) return spsw__srv_fail(s, w->err, "cannot encode BLOCK");
        rc = spsw__srv_send_to(s, i, w->p, w->len, deadline);
        if (rc == 0) {
            int pr = spsw__srv_pump(s, 0, drain); /* what is queued, no waiting */
            if (pr < 0) rc = pr;
        }
    }
    return rc;
}

/* Step 3 (file mode): every node's block, copied out of the volume. */
static int send_blocks(spsw_server_t *s, double deadline, start_t *st)
{
    uint8_t *blk = NULL;
    size_t blk_cap = 0;
    int rc = 0;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
    spsw_volume_desc_t vd;
    spsw_volume_get_desc(s->volume, &vd);
    for (int i = 0; i < s->nnodes && rc == 0; i++) {
        const spsw_box_t *g = &s->nodes[i].ghost;
        size_t bytes = spsw_dtype_size(vd.dtype);
        for (int d = 0; d < 3; d++) bytes *= (size_t)(g->hi[d] - g->lo[d]);
        if (bytes > blk_cap) {
            spsw__srv_free(s, blk);
            blk = spsw__srv_alloc(s, bytes);
            blk_cap = blk ? bytes : 0;
            if (!blk) {
                rc = spsw__srv_fail(s, SPSW_ENOMEM, "out of memory for a block of %zu bytes", bytes);
                break;
            }
        }
        rc = spsw_volume_copy_region(s->volume, g->lo, g->hi, blk, bytes);
        if (rc) {
            spsw__srv_fail(s, rc, "cannot copy the block of node %d", i);
            break;
        }
        const spsw__srv_phase_t drain = {"during start-up", on_register, start_msg, NULL, st};
        rc = spsw__srv_send_block(s, i, blk, bytes, deadline, &drain, &w);
    }
    spsw__srv_free(s, blk);
    spsw__wbuf_free(&w);
    return rc;
}

int spsw__srv_push_from_file(spsw_server_t *s, int i, double deadline, const spsw__srv_phase_t *drain,
                             spsw__wbuf_t *w)
{
    spsw_volume_t *blk = NULL;
    char err[512] = "";
    spsw_read_opts_t o = s->vopts;
    o.max_bytes = s->net.lim.max_volume_bytes;
    int rc = spsw_volume_read_region(&blk, s->vpath, &s->nodes[i].ghost, &o, err, sizeof err);
    if (rc) return spsw__srv_fail(s, rc, "cannot read the block of node %d: %s", i, err[0] ? err : spsw_strerror(rc));
    spsw_volume_desc_t d;
    spsw_volume_get_desc(blk, &d);
    size_t bytes = spsw_dtype_size(d.dtype);
    for (int k = 0; k < 3; k++) bytes *= (size_t)d.dims[k];
    if ((uint8_t)d.dtype != s->file_dtype) rc = spsw__srv_fail(s, SPSW_EFORMAT, "%s changed while the server ran", s->vpath);
    if (rc == 0) rc = spsw__srv_send_block(s, i, d.data, bytes, deadline, drain, w);
    spsw_volume_destroy(blk);
    if (rc == 0) spsw__log(&s->net, SPSW_LOG_DEBUG, "node %d: block of %zu bytes pushed from %s", i, bytes, s->vpath);
    return rc;
}

/* Step 3 (file mode, distribution by file): LOAD to every node. */
static int send_loads(spsw_server_t *s, double deadline)
{
    spsw__msg_load_t m;
    memset(&m, 0, sizeof m);
    m.session = s->session;
    m.flags = s->distribute == SPSW_DISTRIBUTE_AUTO ? SPSW__LOAD_FALLBACK : 0;
    if (s->vopts.dims[0] > 0 && spsw_dtype_size(s->vopts.dtype)) { /* a raw file's description */
        for (int k = 0; k < 3; k++) m.dims[k] = s->vopts.dims[k];
        m.dtype = (uint8_t)s->vopts.dtype;
        m.big_endian = s->vopts.big_endian != 0;
        m.header_bytes = s->vopts.header_bytes;
    }
    snprintf(m.path, sizeof m.path, "%s", s->vpath);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
    spsw__enc_load(&w, &m);
    int rc = w.err ? spsw__srv_fail(s, w.err, "cannot encode LOAD") : 0;
    for (int i = 0; i < s->nnodes && rc == 0; i++) {
        rc = spsw__srv_send_to(s, i, w.p, w.len, deadline);
        s->nodes[i].loading = rc == 0;
    }
    spsw__wbuf_free(&w);
    if (rc == 0)
        spsw__log(&s->net, SPSW_LOG_INFO, "%d nodes read their blocks from %s (%s)", s->nnodes, s->vpath,
                  s->distribute == SPSW_DISTRIBUTE_AUTO ? "auto: pushed to those that cannot" : "read");
    return rc;
}

/* Step 4: wait until every node is ready (or one failed); under AUTO,
 * push the blocks of the nodes that could not read theirs. */
static int wait_ready(spsw_server_t *s, double deadline, start_t *st)
{
    const spsw__srv_phase_t ph = {"during start-up", on_register, start_msg, all_ready, st};
    int rc;
    for (;;) {
        rc = spsw__srv_pump(s, deadline, &ph);
        if (rc <= 0 || s->node_failed[0]) break;
        int pushed = 0;
        for (int i = 0; i < s->nnodes && rc > 0; i++) {
            if (!s->nodes[i].want_push) continue;
            s->nodes[i].want_push = 0;
            spsw__wbuf_t w;
            spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
            const spsw__srv_phase_t drain = {"during start-up", on_register, start_msg, NULL, st};
            int pr = spsw__srv_push_from_file(s, i, deadline, &drain, &w);
            spsw__wbuf_free(&w);
            if (pr < 0) return pr;
            pushed = 1;
        }
        if (!pushed) break;
    }
    if (rc < 0) return rc;
    if (s->node_failed[0]) return spsw__srv_fail(s, SPSW_ENODE, "start-up failed: %s", s->node_failed);
    if (rc == 0) {
        char nm[400] = "?";
        for (int i = 0; i < s->nnodes; i++)
            if (!s->nodes[i].ready) {
                spsw__srv_node_name(s, i, nm, sizeof nm);
                break;
            }
        return spsw__srv_fail(s, SPSW_ETIMEOUT, "%d of %d nodes ready within %d ms; not ready: %s", st->nready,
                              s->nnodes, s->startup_timeout_ms, nm);
    }
    return 0;
}

SPSW_API int spsw_server_start(spsw_server_t *s)
{
    if (!s) return SPSW_EINVAL;
    if (s->started) return spsw__srv_fail(s, SPSW_ESTATE, "server already started");
    if (s->part)
        return spsw__srv_fail(s, SPSW_ESTATE, "an earlier start failed after the assignment; destroy the server "
                                              "and create a new one");
    const double t0 = spsw__now_ms();
    const double deadline = s->startup_timeout_ms < 0 ? 1e300 : t0 + s->startup_timeout_ms;
    start_t st = {0};
    s->session = spsw__session_token();
    int rc = register_all(s, deadline, &st);
    if (rc == 0) rc = assign_all(s, deadline);
    if (rc == 0 && !s->declared && s->distribute == SPSW_DISTRIBUTE_PUSH) rc = send_blocks(s, deadline, &st);
    if (rc == 0 && !s->declared && s->distribute != SPSW_DISTRIBUTE_PUSH) rc = send_loads(s, deadline);
    if (rc) return rc;
    if (s->node_failed[0]) return spsw__srv_fail(s, SPSW_ENODE, "start-up failed: %s", s->node_failed);
    rc = wait_ready(s, deadline, &st);
    if (rc) return rc;
    s->started = 1;
    s->volume = NULL; /* no longer needed */
    spsw__log(&s->net, SPSW_LOG_INFO, "%d nodes ready in %.0f ms", s->nnodes, spsw__now_ms() - t0);
    return 0;
}
