/* The spsw render node's start-up: ASSIGN (box, ghost box, compositing
 * schedule), the block in BLOCK chunks, the transfer function, READY. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "node_internal.h"

static int become_ready(spsw_node_t *n)
{
    int rc = spsw_renderer_create(&n->r, n_al(n));
    if (!rc) rc = spsw_renderer_set_threads(n->r, n->threads);
    /* a borrowed in-situ block may be rewritten in place at any time (its
     * owner need not tell): preprocess it every frame, keep nothing */
    if (!rc && n->insitu) rc = spsw_renderer_set_cache_limit(n->r, 0);
    if (rc) return spsw__nd_fail(n, rc, "cannot create the renderer: %s", spsw_strerror(rc));
    n->state = ST_READY;
    n->w.len = 0;
    spsw__enc_simple(&n->w, SPSW__MSG_READY, 0, n->as.index);
    rc = n->w.err ? n->w.err : spsw__nd_send_srv(n, n->w.p, n->w.len);
    if (rc) return spsw__nd_fail(n, rc, "cannot send READY");
    return 0;
}

/* n->vol over n->block (the ghost box, packed, in the node's memory). */
static int wrap_block(spsw_node_t *n)
{
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = (spsw_dtype_t)n->as.dtype;
    for (int i = 0; i < 3; i++) {
        d.dims[i] = n->as.ghost.hi[i] - n->as.ghost.lo[i];
        d.offset[i] = n->as.ghost.lo[i];
        d.domain[i] = n->as.domain[i];
        d.spacing[i] = n->as.spacing[i];
    }
    d.data = n->block;
    return spsw_volume_create(&n->vol, &d, n_al(n));
}

/* ---------------------------------------------------------------- server messages */
int spsw__nd_on_assign(spsw_node_t *n, const spsw__rx_t *rx)
{
    spsw__msg_assign_t a;
    if (n->state != ST_REGISTERED) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", &rx->hdr, "already assigned");
        return 0;
    }
    if (spsw__dec_assign(rx->payload, rx->plen, &n->net.lim, &a) != 0) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "bad ASSIGN");
        return 0;
    }
    if ((a.dtype == 0) != (n->insitu != NULL)) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr,
                   n->insitu ? "ASSIGN with a block for an in-situ node" : "ASSIGN without a block");
        return 0;
    }
    if (n->insitu && memcmp(&a.owned, &n->insitu_owned, sizeof a.owned) != 0) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "ASSIGN of another box than declared");
        return 0;
    }
    n->front = n_alloc(n, (size_t)a.kdnodes);
    n->block = n->insitu ? NULL : n_alloc(n, a.block_bytes ? (size_t)a.block_bytes : 1);
    if ((!n->block && !n->insitu) || !n->front) return spsw__nd_fail(n, SPSW_ENOMEM, "out of memory for a block of %llu bytes",
                                (unsigned long long)a.block_bytes);
    if (a.target >= 0) {
        if (spsw__nd_connect_target(n, a.target_endpoint) != 0)
            return spsw__nd_fail(n, SPSW_ENET, "cannot connect to node %d at %s", a.target, a.target_endpoint);
    }
    n->as = a;
    n->block_got = 0;
    n->state = ST_ASSIGNED;
    snprintf(n->net.who, sizeof n->net.who, "node %d", a.index);
    spsw__log(&n->net, SPSW_LOG_INFO, "box [%d,%d)x[%d,%d)x[%d,%d) of %dx%dx%d, %u merges, sends to %s%s",
              a.owned.lo[0], a.owned.hi[0], a.owned.lo[1], a.owned.hi[1], a.owned.lo[2], a.owned.hi[2],
              a.domain[0], a.domain[1], a.domain[2], (unsigned)a.nmerge,
              a.target < 0 ? "the server" : "node ", a.target < 0 ? "" : a.target_endpoint);
    if (n->insitu) return become_ready(n);
    return 0;
}

int spsw__nd_on_block(spsw_node_t *n, const spsw__rx_t *rx)
{
    uint64_t off, total;
    const uint8_t *data;
    size_t len;
    if (n->state != ST_ASSIGNED) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", &rx->hdr, "BLOCK when not receiving a block");
        return 0;
    }
    if (spsw__dec_block(rx->payload, rx->plen, &off, &total, &data, &len) != 0 ||
        total != n->as.block_bytes || off != n->block_got) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "bad BLOCK (offset/total)");
        return 0;
    }
    memcpy(n->block + off, data, len);
    n->block_got += len;
    if (n->block_got < total) return 0;
    int rc = wrap_block(n);
    if (rc) return spsw__nd_fail(n, rc, "cannot wrap the received block: %s", spsw_strerror(rc));
    rc = become_ready(n);
    if (rc) return rc;
    spsw__log(&n->net, SPSW_LOG_DEBUG, "block of %llu bytes received", (unsigned long long)total);
    return 0;
}

/* LOAD's read: the ghost box straight into n->block, the node's
 * allocator's memory (allocated at ASSIGN, as for BLOCKs), by
 * spsw_volume_read_region_into after the header is checked against the
 * ASSIGN: no copy of the block, and nothing allocated beyond the reader's
 * few MiB of scratch (a gzip stream is inflated once, up to the box's
 * last byte). */
static int load_block(spsw_node_t *n, const char *path, const spsw_read_opts_t *o, char *err, size_t errlen)
{
    spsw_read_info_t info;
    int rc = spsw_volume_read_header(path, o, &info, err, errlen);
    if (rc) return rc;
    const spsw_box_t *g = &n->as.ghost;
    const size_t want = spsw_dtype_size(info.dtype) * (size_t)(g->hi[0] - g->lo[0]) *
                        (size_t)(g->hi[1] - g->lo[1]) * (size_t)(g->hi[2] - g->lo[2]);
    if ((uint8_t)info.dtype != n->as.dtype || memcmp(info.dims, n->as.domain, sizeof info.dims) != 0 ||
        want != (size_t)n->as.block_bytes) {
        snprintf(err, errlen, "%.300s: %dx%dx%d of dtype %d, the server's is %dx%dx%d of dtype %d", path,
                 info.dims[0], info.dims[1], info.dims[2], (int)info.dtype, n->as.domain[0], n->as.domain[1],
                 n->as.domain[2], (int)n->as.dtype);
        return SPSW_EFORMAT;
    }
    spsw_dtype_t dt;
    rc = spsw_volume_read_region_into(path, g, o, n->block, (size_t)n->as.block_bytes, &dt, err, errlen);
    if (rc == SPSW_OK && (uint8_t)dt != n->as.dtype) rc = SPSW_EFORMAT; /* the file changed under us */
    return rc;
}

/* LOAD: read the ghost box from the file the server names (distribution
 * by file), check it against the ASSIGN, READY.  When the read fails: with
 * SPSW__LOAD_FALLBACK an ERROR and the block comes in BLOCKs; else the
 * node fails (the run loop sends the ERROR). */
int spsw__nd_on_load(spsw_node_t *n, const spsw__rx_t *rx)
{
    spsw__msg_load_t *m = n_alloc(n, sizeof *m);
    if (!m) return spsw__nd_fail(n, SPSW_ENOMEM, "out of memory");
    if (n->state != ST_ASSIGNED || n->insitu || n->block_got != 0) {
        n_free(n, m);
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", &rx->hdr, "LOAD when not waiting for a block");
        return 0;
    }
    if (spsw__dec_load(rx->payload, rx->plen, m) != 0 || m->session != n->as.session) {
        n_free(n, m);
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "bad LOAD");
        return 0;
    }
    spsw_read_opts_t o;
    memset(&o, 0, sizeof o);
    for (int i = 0; i < 3; i++) {
        o.dims[i] = m->dims[i];
        o.spacing[i] = n->as.spacing[i]; /* the server's: the same as a pushed block */
    }
    o.dtype = (spsw_dtype_t)m->dtype;
    o.big_endian = m->big_endian;
    o.header_bytes = (size_t)m->header_bytes;
    o.max_bytes = n->net.lim.max_volume_bytes;
    char err[600] = "";
    int rc = load_block(n, m->path, &o, err, sizeof err);
    const int fallback = (m->flags & SPSW__LOAD_FALLBACK) != 0;
    char path[80];
    snprintf(path, sizeof path, "%.70s", m->path);
    n_free(n, m);
    if (rc) {
        if (!fallback) return spsw__nd_fail(n, rc, "cannot read its block: %s", err[0] ? err : spsw_strerror(rc));
        spsw__log(&n->net, SPSW_LOG_WARN, "cannot read its block (%s): asking the server to push it", err);
        spsw__nd_send_error(n, 0, rc, err[0] ? err : spsw_strerror(rc));
        return 0; /* BLOCKs follow */
    }
    rc = wrap_block(n);
    if (rc) return spsw__nd_fail(n, rc, "cannot wrap the block read: %s", spsw_strerror(rc));
    rc = become_ready(n);
    if (rc) return rc;
    spsw__log(&n->net, SPSW_LOG_DEBUG, "block of %llu bytes read from %s", (unsigned long long)n->as.block_bytes, path);
    return 0;
}

int spsw__nd_on_tf(spsw_node_t *n, const spsw__rx_t *rx)
{
    spsw__msg_tf_t m;
    if (n->state != ST_READY) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", &rx->hdr, "TF before the block is complete");
        return 0;
    }
    if (spsw__dec_tf(rx->payload, rx->plen, &n->net.lim, &m) != 0) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "bad TF");
        return 0;
    }
    spsw_tf_t *tf = NULL;
    float *tab = n_alloc(n, (size_t)m.entries * 4 * sizeof(float));
    if (!tab) return spsw__nd_fail(n, SPSW_ENOMEM, "out of memory for a transfer function");
    spsw__floats_from_le(tab, m.table_le, (size_t)m.entries * 4);
    int rc = spsw_tf_create(&tf, m.entries, m.vmin, m.vmax, n_al(n));
    if (!rc) rc = spsw_tf_set_table(tf, tab, m.entries);
    if (!rc) rc = spsw_tf_set_gradient_ramp(tf, m.g_lo, m.g_hi);
    n_free(n, tab);
    if (!rc) rc = spsw_renderer_set_tf(n->r, tf);
    if (rc) {
        spsw_tf_destroy(tf);
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "TF refused by the core");
        return 0;
    }
    spsw_tf_destroy(n->tf);
    n->tf = tf;
    n->tf_serial = m.serial;
    n->have_tf = 1;
    return 0;
}

/* ---------------------------------------------------------------- SWAP_PLAN (binary swap) */
static int swap_link(spsw_node_t *n, int k, const char *endpoint)
{
    if (n->mem) return 0; /* the in-memory transport: every swap send goes to on_send */
    void *s = zmq_socket(n->ctx, ZMQ_DEALER);
    if (!s) return SPSW_ENET;
    if (spsw__sock_common(&n->net, s, 0, 0) != 0 || spsw__sock_curve(&n->net, s, 0) != 0 || zmq_connect(s, endpoint) != 0) {
        int zero = 0;
        zmq_setsockopt(s, ZMQ_LINGER, &zero, sizeof zero);
        zmq_close(s);
        return SPSW_ENET;
    }
    n->swap_out[k] = s;
    return 0;
}

/* The node's part of the binary-swap schedule, after its ASSIGN (again
 * after a replacement: the new plan replaces the old one): checked against
 * the ASSIGN (session, indices, kd nodes, the whole box), then one link per
 * partner it sends to.  A plan that fails the checks is dropped and the
 * earlier one, if any, stays. */
int spsw__nd_on_swap_plan(spsw_node_t *n, const spsw__rx_t *rx)
{
    spsw__msg_swap_plan_t *m = n_alloc(n, sizeof *m);
    if (!m) return spsw__nd_fail(n, SPSW_ENOMEM, "out of memory");
    const char *why = NULL;
    if (n->state == ST_REGISTERED) {
        n_free(n, m);
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", &rx->hdr, "SWAP_PLAN before ASSIGN");
        return 0;
    }
    if (spsw__dec_swap_plan(rx->payload, rx->plen, &n->net.lim, m) != 0) why = "bad SWAP_PLAN";
    else if (m->session != n->as.session) why = "SWAP_PLAN of another session";
    if (!why) {
        const int nn = n->as.nnodes, self = n->as.index;
        if (m->fold_to >= nn || m->fold_from >= nn || m->fold_to == self || m->fold_from == self ||
            m->fold_kdnode >= n->as.kdnodes)
            why = "SWAP_PLAN fold outside the cluster";
        for (uint32_t r = 0; !why && r < m->nrounds; r++)
            if (m->round[r].partner >= nn || m->round[r].partner == self || m->round[r].kdnode >= n->as.kdnodes)
                why = "SWAP_PLAN round outside the cluster";
        for (int d = 0; !why && d < 3; d++)
            if (m->whole.hi[d] > n->as.domain[d] || m->whole.lo[d] > n->as.owned.lo[d] ||
                m->whole.hi[d] < n->as.owned.hi[d])
                why = "SWAP_PLAN region does not hold the node's box";
    }
    if (why) {
        n_free(n, m);
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, why);
        return 0;
    }
    /* a later plan (after a node was replaced: new endpoints) replaces this
     * one: its links go, a swap frame in progress is abandoned */
    for (int k = 0; k <= SPSW__SWAP_MAX_ROUNDS; k++) {
        if (n->swap_out[k]) {
            int zero = 0;
            zmq_setsockopt(n->swap_out[k], ZMQ_LINGER, &zero, sizeof zero);
            zmq_close(n->swap_out[k]);
            n->swap_out[k] = NULL;
        }
        n->spend[k].valid = 0;
    }
    if (n->have_swap && n->busy && n->h_swap) {
        spsw__log(&n->net, SPSW_LOG_WARN, "frame %u abandoned: a new swap plan", (unsigned)n->frame);
        n->busy = 0;
    }
    n->have_swap = 0;
    int rc = 0;
    if (m->fold_to >= 0) rc = swap_link(n, SPSW__SWAP_MAX_ROUNDS, m->fold_endpoint);
    for (uint32_t r = 0; !rc && r < m->nrounds; r++) rc = swap_link(n, (int)r, m->round[r].endpoint);
    if (rc) {
        n_free(n, m);
        return spsw__nd_fail(n, rc, "cannot connect to its binary-swap partners");
    }
    n->sw = *m;
    n->have_swap = 1;
    spsw__log(&n->net, SPSW_LOG_DEBUG, "binary swap: %u rounds%s", (unsigned)m->nrounds,
              m->fold_to >= 0 ? ", folds into its sibling" : m->fold_from >= 0 ? ", takes its sibling's fold" : "");
    n_free(n, m);
    return 0;
}
