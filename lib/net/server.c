/* The spsw server object: create/destroy, settings, accessors, and the one
 * receive loop every phase runs (see server_internal.h).  Start-up is in
 * server_start.c, frames in server_frame.c. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <math.h>
#include <string.h>

#include "server_internal.h"

int spsw__srv_fail(spsw_server_t *s, int code, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    spsw__vsetmsg(s->errmsg, sizeof s->errmsg, fmt, ap);
    va_end(ap);
    spsw__log(&s->net, SPSW_LOG_DEBUG, "%s", s->errmsg);
    return code;
}


SPSW_API void spsw_server_opts_default(spsw_server_opts_t *o)
{
    if (!o) return;
    memset(o, 0, sizeof *o);
    o->bind = "tcp://127.0.0.1:*";
    o->nodes = 1;
    o->startup_timeout_ms = 60000;
    o->frame_timeout_ms = 5000;
    o->heartbeat_ms = 1000;
    spsw_net_limits_default(&o->limits);
    o->log_level = SPSW_LOG_INFO;
}

const char *spsw__srv_node_name(const spsw_server_t *s, int i, char *buf, size_t cap)
{
    const snode_t *nd = &s->nodes[i];
    if (nd->decl.flags & SPSW__REG_RANK) /* the rank's own number (in situ: its MPI rank) first */
        snprintf(buf, cap, "rank %d (node %d, pid %ld on %s, %s)", (int)nd->decl.user_rank, i, nd->pid,
                 nd->host[0] ? nd->host : "?", nd->endpoint);
    else
        snprintf(buf, cap, "node %d (pid %ld on %s, %s)", i, nd->pid, nd->host[0] ? nd->host : "?", nd->endpoint);
    return buf;
}

int spsw__srv_find_node(const spsw_server_t *s, const uint8_t *id, size_t idlen)
{
    for (int i = 0; i < s->nreg; i++)
        if (s->nodes[i].idlen == idlen && memcmp(s->nodes[i].id, id, idlen) == 0) return i;
    return -1;
}

static void peer_label(const spsw_server_t *s, const spsw__rx_t *rx, char *buf, size_t cap)
{
    int i = spsw__srv_find_node(s, rx->id, rx->idlen);
    if (i >= 0) {
        snprintf(buf, cap, "node %d", i);
        return;
    }
    int k = snprintf(buf, cap, "unregistered peer 0x");
    for (size_t j = 0; j < rx->idlen && j < 8 && k + 3 < (int)cap; j++)
        k += snprintf(buf + k, cap - (size_t)k, "%02x", rx->id[j]);
}

/* Distribution by file: the header of the volume file (domain, spacing,
 * dtype), never its voxels. */
static int server_file(spsw_server_t *s, const spsw_server_opts_t *o, char *err, size_t errlen)
{
    if (o->distribute != SPSW_DISTRIBUTE_READ && o->distribute != SPSW_DISTRIBUTE_AUTO) {
        if (err) snprintf(err, errlen, "distribute must be push, read or auto");
        return SPSW_EINVAL;
    }
    if (!o->volume_path || !o->volume_path[0] || strlen(o->volume_path) > SPSW__PATH_MAX) {
        if (err) snprintf(err, errlen, "distribution by reading needs a volume path (1..%d bytes)", SPSW__PATH_MAX);
        return SPSW_EINVAL;
    }
    s->vpath = spsw__alloc(&s->alloc, strlen(o->volume_path) + 1);
    if (!s->vpath) return SPSW_ENOMEM;
    strcpy(s->vpath, o->volume_path);
    if (o->read_opts) s->vopts = *o->read_opts;
    s->vopts.array = NULL;
    s->vopts.max_bytes = 0;
    spsw_read_info_t info;
    char rerr[512] = "";
    int rc = spsw_volume_read_header(s->vpath, &s->vopts, &info, rerr, sizeof rerr);
    if (rc) {
        if (err) snprintf(err, errlen, "%s", rerr[0] ? rerr : spsw_strerror(rc));
        return rc;
    }
    for (int i = 0; i < 3; i++) {
        s->domain[i] = info.dims[i];
        s->spacing[i] = info.spacing[i] > 0 ? info.spacing[i] : 1.0;
    }
    s->file_dtype = (uint8_t)info.dtype;
    s->distribute = o->distribute;
    s->volume = NULL;
    return 0;
}

/* The object and its settings, no transport yet. */
static int server_new(spsw_server_t **out, const spsw_server_opts_t *o, char *err, size_t errlen)
{
    if (err && errlen) err[0] = '\0';
    if (!out || !o) return SPSW_EINVAL;
    *out = NULL;
    spsw_net_limits_t lim;
    spsw__copy_limits(&lim, &o->limits);
    if (o->nodes < 1 || o->nodes > lim.max_nodes) {
        if (err) snprintf(err, errlen, "nodes must be 1..%d", lim.max_nodes);
        return SPSW_EINVAL;
    }
    spsw_server_t *s = spsw__calloc(o->alloc, 1, sizeof *s);
    if (!s) return SPSW_ENOMEM;
    spsw__alloc_copy(&s->alloc, o->alloc);
    s->net.log = o->log;
    s->net.log_user = o->log_user;
    s->net.log_level = o->log_level;
    s->net.lim = lim;
    s->net.curve = o->curve;
    snprintf(s->net.who, sizeof s->net.who, "server");
    s->nnodes = o->nodes;
    s->volume = o->volume;
    s->startup_timeout_ms = o->startup_timeout_ms;
    s->frame_timeout_ms = o->frame_timeout_ms > 0 ? o->frame_timeout_ms : 5000;
    s->heartbeat_ms = o->heartbeat_ms;
    s->ert = 1.0f;
    s->step = 0.5f;
    s->supersample = 1;
    spsw_shading_default(&s->shading);
    s->nodes = spsw__calloc(&s->alloc, (size_t)s->nnodes, sizeof(snode_t));
    if (!s->nodes) {
        spsw__srv_free(s, s);
        return SPSW_ENOMEM;
    }
    int rc = 0;
    if (o->distribute != SPSW_DISTRIBUTE_PUSH) {
        rc = server_file(s, o, err, errlen);
        if (rc) {
            spsw_server_destroy(s);
            return rc;
        }
    } else if (s->volume) {
        spsw_volume_desc_t d;
        rc = spsw_volume_get_desc(s->volume, &d);
        if (rc == 0) {
            for (int i = 0; i < 3; i++) {
                s->domain[i] = d.domain[i] ? d.domain[i] : d.dims[i];
                s->spacing[i] = d.spacing[i] > 0 ? d.spacing[i] : 1.0;
                if (d.offset[i] != 0 || d.dims[i] != s->domain[i]) rc = SPSW_EINVAL;
            }
        }
        if (rc) {
            if (err) snprintf(err, errlen, "the server's volume must hold the whole domain");
            spsw_server_destroy(s);
            return SPSW_EINVAL;
        }
    } else {
        s->declared = 1; /* the nodes declare their blocks */
    }
    *out = s;
    return 0;
}

/* The ROUTER socket (CURVE and ZAP when configured), bound; the transport on it. */
static int server_sockets(spsw_server_t *s, const spsw_server_opts_t *o, char *err, size_t errlen)
{
    int rc;
    if (o->zmq_context) {
        s->ctx = o->zmq_context;
    } else {
        s->ctx = zmq_ctx_new();
        s->own_ctx = 1;
        if (!s->ctx) {
            return SPSW_ENET;
        }
    }
    rc = spsw__zap_open(&s->net, s->ctx, &s->zap);
    if (rc) {
        if (err) snprintf(err, errlen, "CURVE set-up failed (keys must be 40-character Z85): %s",
                          spsw_strerror(rc));
        return rc;
    }
    s->sock = zmq_socket(s->ctx, ZMQ_ROUTER);
    if (!s->sock) {
        return SPSW_ENET;
    }
    int one = 1;
    zmq_setsockopt(s->sock, ZMQ_ROUTER_MANDATORY, &one, sizeof one);
    rc = spsw__sock_common(&s->net, s->sock, s->heartbeat_ms, 3 * s->heartbeat_ms);
    if (rc == 0) rc = spsw__sock_curve(&s->net, s->sock, 1);
    if (rc) {
        if (err) snprintf(err, errlen, "socket options: %s", spsw_strerror(rc));
        return rc;
    }
    char ep[SPSW__ENDPOINT_MAX];
    if (spsw__endpoint_norm(o->bind ? o->bind : "tcp://127.0.0.1:*", ep, sizeof ep) != 0 ||
        zmq_bind(s->sock, ep) != 0) {
        if (err) snprintf(err, errlen, "cannot bind %s: %s", o->bind ? o->bind : "(null)",
                          zmq_strerror(zmq_errno()));
        return SPSW_ENET;
    }
    spsw__last_endpoint(s->sock, s->endpoint, sizeof s->endpoint);
    spsw__tp_zmq(&s->tp, &s->net, s->sock, s->zap);
    spsw__log(&s->net, SPSW_LOG_INFO, "listening on %s for %d nodes", s->endpoint, s->nnodes);
    return 0;
}

/* A server on ZeroMQ sockets (m NULL) or on the in-memory transport m. */
static int server_create(spsw_server_t **out, const spsw_server_opts_t *o, spsw__tp_mem_t *m, char *err,
                         size_t errlen)
{
    if (err && errlen) err[0] = '\0';
    if (!out) return SPSW_EINVAL;
    *out = NULL;
    spsw_server_t *s = NULL;
    int rc = server_new(&s, o, err, errlen);
    if (rc) return rc;
    if (m) {
        spsw__tp_mem(&s->tp, &s->net, m);
        snprintf(s->endpoint, sizeof s->endpoint, "mem://");
    } else if ((rc = server_sockets(s, o, err, errlen)) != 0) {
        spsw_server_destroy(s);
        return rc;
    }
    *out = s;
    return 0;
}

SPSW_API int spsw_server_create(spsw_server_t **out, const spsw_server_opts_t *o, char *err,
                                size_t errlen)
{
    return server_create(out, o, NULL, err, errlen);
}

int spsw__server_create_mem(spsw_server_t **out, const spsw_server_opts_t *o, spsw__tp_mem_t *m, char *err,
                            size_t errlen)
{
    return m ? server_create(out, o, m, err, errlen) : SPSW_EINVAL;
}


static void send_stop(spsw_server_t *s)
{
    if (!s->tp.send || s->stopped) return;
    uint8_t buf[SPSW__HDR_SIZE];
    spsw__wbuf_t w;
    spsw__wbuf_fixed(&w, buf, sizeof buf);
    spsw__enc_simple(&w, SPSW__MSG_STOP, s->frame, SPSW__SENDER_SERVER);
    for (int i = 0; i < s->nreg; i++)
        if (s->nodes[i].idlen > 0)
            s->tp.send(&s->tp, s->nodes[i].id, s->nodes[i].idlen, buf, w.len, spsw__now_ms() + 100);
    s->stopped = 1;
}

SPSW_API int spsw_server_stop(spsw_server_t *s)
{
    if (!s) return SPSW_EINVAL;
    send_stop(s);
    return 0;
}

SPSW_API void spsw_server_destroy(spsw_server_t *s)
{
    if (!s) return;
    send_stop(s);
    if (s->hk.destroy) s->hk.destroy(s->hk.user);
    if (s->sock) zmq_close(s->sock);
    if (s->zap) zmq_close(s->zap);
    if (s->own_ctx && s->ctx) zmq_ctx_term(s->ctx);
    spsw_partition_destroy(s->part);
    spsw__srv_free(s, s->front);
    spsw__srv_free(s, s->swap);
    spsw__srv_free(s, s->piece_got);
    spsw__srv_free(s, s->tf_table);
    spsw_tf_destroy(s->tf_obj);
    spsw__srv_free(s, s->base.rgba);
    spsw__srv_partial_free(s);
    spsw__srv_free(s, s->vpath);
    spsw__srv_free(s, s->nodes);
    spsw__srv_free(s, s);
}

SPSW_API const char *spsw_server_endpoint(const spsw_server_t *s) { return s ? s->endpoint : ""; }
SPSW_API const char *spsw_server_errmsg(const spsw_server_t *s) { return s ? s->errmsg : ""; }

SPSW_API int spsw_server_get_stats(const spsw_server_t *s, spsw_net_stats_t *st)
{
    if (!s || !st) return SPSW_EINVAL;
    *st = s->net.stats;
    return 0;
}

SPSW_API int spsw_server_node_info(const spsw_server_t *s, int i, spsw_server_node_info_t *out)
{
    if (!s || !out || i < 0 || i >= s->nreg) return SPSW_EINVAL;
    memset(out, 0, sizeof *out);
    out->index = i;
    out->pid = s->nodes[i].pid;
    snprintf(out->host, sizeof out->host, "%s", s->nodes[i].host);
    snprintf(out->endpoint, sizeof out->endpoint, "%s", s->nodes[i].endpoint);
    out->owned = s->nodes[i].owned;
    out->ghost = s->nodes[i].ghost;
    return 0;
}

SPSW_API int spsw_server_set_tf(spsw_server_t *s, const spsw_tf_t *tf)
{
    if (!s || !tf) return SPSW_EINVAL;
    spsw_tf_info_t info;
    int rc = spsw_tf_get_info(tf, &info);
    if (rc) return rc;
    if (info.entries < 2 || info.entries > s->net.lim.max_tf_entries)
        return spsw__srv_fail(s, SPSW_ERANGE, "transfer function of %d entries (limit %d)", info.entries,
                    s->net.lim.max_tf_entries);
    spsw_tf_t *copy = NULL;
    rc = spsw_tf_create(&copy, info.entries, info.vmin, info.vmax, &s->alloc);
    if (!rc) rc = spsw_tf_set_table(copy, info.table, info.entries);
    if (rc) {
        spsw_tf_destroy(copy);
        return rc;
    }
    float *t = spsw__srv_alloc(s, sizeof(float) * 4 * (size_t)info.entries);
    if (!t) {
        spsw_tf_destroy(copy);
        return SPSW_ENOMEM;
    }
    spsw_tf_destroy(s->tf_obj);
    s->tf_obj = copy;
    memcpy(t, info.table, sizeof(float) * 4 * (size_t)info.entries);
    spsw__srv_free(s, s->tf_table);
    s->tf_table = t;
    s->tf = info;
    s->tf.table = t;
    s->tf_serial++;
    return 0;
}

SPSW_API int spsw_server_set_shading(spsw_server_t *s, const spsw_shading_t *sh)
{
    if (!s) return SPSW_EINVAL;
    if (sh) {
        if (sh->n_lights < 0 || sh->n_lights > SPSW_MAX_LIGHTS) return SPSW_EINVAL;
        s->shading = *sh;
    } else {
        spsw_shading_default(&s->shading);
    }
    return 0;
}

SPSW_API int spsw_server_set_ert(spsw_server_t *s, float threshold)
{
    if (!s || !(threshold > 0.0f && threshold <= 1.0f)) return SPSW_EINVAL;
    s->ert = threshold;
    return 0;
}

SPSW_API int spsw_server_set_mode(spsw_server_t *s, spsw_mode_t mode)
{
    if (!s || (int)mode < 0 || (int)mode >= SPSW_MODE_COUNT) return SPSW_EINVAL;
    s->mode = mode;
    return 0;
}

SPSW_API int spsw_server_set_supersample(spsw_server_t *s, int supersample)
{
    if (!s || supersample < 1 || supersample > SPSW_MAX_SUPERSAMPLE) return SPSW_EINVAL;
    s->supersample = supersample;
    return 0;
}

SPSW_API int spsw_server_set_method(spsw_server_t *s, spsw_method_t method, float step)
{
    if (!s || (method != SPSW_SHEARWARP && method != SPSW_RAYCAST) || !(step >= 0.01f && step <= 16.0f))
        return SPSW_EINVAL;
    s->method = method;
    s->step = step;
    return 0;
}

SPSW_API int spsw_server_set_compositing(spsw_server_t *s, spsw_compositing_t c)
{
    if (!s || (c != SPSW_COMPOSITING_TREE && c != SPSW_COMPOSITING_SWAP && c != SPSW_COMPOSITING_AUTO))
        return SPSW_EINVAL;
    s->compositing = (int)c;
    s->swap_warned = 0;
    return 0;
}

SPSW_API spsw_compositing_t spsw_server_get_compositing(const spsw_server_t *s)
{
    return s ? (spsw_compositing_t)s->compositing : SPSW_COMPOSITING_TREE;
}

SPSW_API int spsw_server_last_compositing(const spsw_server_t *s) { return s ? s->last_comp : SPSW_EINVAL; }

SPSW_API int spsw_server_set_crop(spsw_server_t *s, const spsw_box_t *crop)
{
    if (!s) return SPSW_EINVAL;
    if (crop) {
        for (int d = 0; d < 3; d++)
            if (crop->lo[d] >= crop->hi[d]) return SPSW_EINVAL;
        s->crop = *crop;
    }
    s->has_crop = crop != NULL;
    return 0;
}

SPSW_API int spsw_server_set_clip_planes(spsw_server_t *s, const double planes[][4], int n)
{
    if (!s || n < 0 || n > SPSW_MAX_CLIP_PLANES || (n > 0 && !planes)) return SPSW_EINVAL;
    for (int i = 0; i < n; i++) {
        for (int c = 0; c < 4; c++)
            if (!isfinite(planes[i][c])) return SPSW_EINVAL;
        if (planes[i][0] == 0 && planes[i][1] == 0 && planes[i][2] == 0) return SPSW_EINVAL;
    }
    for (int i = 0; i < n; i++) memcpy(s->clip[i], planes[i], sizeof s->clip[i]);
    s->nclip = n;
    return 0;
}

SPSW_API int spsw_server_set_warp(spsw_server_t *s, spsw_warp_fn warp, void *user)
{
    if (!s) return SPSW_EINVAL;
    s->warp = warp;
    s->warp_user = user;
    return 0;
}

SPSW_API int spsw_server_last_base(const spsw_server_t *s, const spsw_plane_t **base,
                                   const spsw_factor_t **f)
{
    if (!s) return SPSW_EINVAL;
    if (!s->have_base) return SPSW_ESTATE;
    if (base) *base = &s->base;
    if (f) *f = &s->factor;
    return 0;
}

int spsw__srv_send_to(spsw_server_t *s, int i, const void *buf, size_t len, double deadline)
{
    char nm[400];
    if (s->nodes[i].vacant && !s->nodes[i].assigning)
        return spsw__srv_fail(s, SPSW_ENODE, "%s is gone: its slot is vacant until a new node registers",
                              spsw__srv_node_name(s, i, nm, sizeof nm));
    int rc = s->tp.send(&s->tp, s->nodes[i].id, s->nodes[i].idlen, buf, len, deadline);
    if (rc) {
        spsw__srv_node_name(s, i, nm, sizeof nm);
        if (rc == SPSW_ENODE && s->started) spsw__srv_vacate(s, i, "not connected");
        if (rc == SPSW_ENODE) return spsw__srv_fail(s, SPSW_ENODE, "%s is not connected (gone?)", nm);
        if (rc == SPSW_ETIMEOUT) return spsw__srv_fail(s, SPSW_ETIMEOUT, "%s does not take messages (queue full)", nm);
        return spsw__srv_fail(s, rc, "sending to %s failed", nm);
    }
    return 0;
}


int spsw__srv_endpoint_ok(spsw_server_t *s, const spsw__rx_t *rx, const char *from, const char *endpoint)
{
    if (strncmp(endpoint, "tcp://", 6) == 0 || strncmp(endpoint, "ipc://", 6) == 0 ||
        strncmp(endpoint, "inproc://", 9) == 0)
        return 1;
    spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "REGISTER endpoint is not tcp/ipc/inproc");
    return 0;
}

void spsw__srv_refuse(spsw_server_t *s, const spsw__rx_t *rx, const char *why)
{
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
    spsw__enc_error(&w, 0, SPSW__SENDER_SERVER, SPSW_ESTATE, why);
    if (!w.err) s->tp.send(&s->tp, rx->id, rx->idlen, w.p, w.len, spsw__now_ms() + 100);
    spsw__wbuf_free(&w);
}

/* The checks every message passes before a phase sees it, then the phase. */
static int dispatch(spsw_server_t *s, spsw__rx_t *rx, const spsw__srv_phase_t *ph)
{
    char from[64];
    peer_label(s, rx, from, sizeof from);
    const int i = spsw__srv_find_node(s, rx->id, rx->idlen);
    if (rx->hdr.type == SPSW__MSG_REGISTER) { /* only start-up registers */
        if (ph->on_register) {
            ph->on_register(s, rx, from);
        } else if (i < 0 && s->started && spsw__srv_vacant_count(s) > 0) {
            spsw__srv_take_vacant(s, rx, from); /* a replacement (server_heal.c) */
        } else {
            spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, ph->name);
            /* a new peer is told, so it stops instead of waiting for an ASSIGN */
            if (i < 0) spsw__srv_refuse(s, rx, "the server has started: all node slots are taken");
        }
        return 0;
    }
    if (i < 0) {
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "not a registered node");
        return 0;
    }
    if (rx->hdr.sender != i) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "sender field does not match the connection");
        return 0;
    }
    if (s->hk.rx && s->hk.rx(s->hk.user, i, rx) == 1) return 0; /* in situ: STEP, consumed */
    if (!ph->on_msg) {
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, ph->name);
        return 0;
    }
    return ph->on_msg(s, rx, i, from, ph->ctx);
}

int spsw__srv_pump(spsw_server_t *s, double deadline_ms, const spsw__srv_phase_t *ph)
{
    for (;;) {
        if (ph->done && ph->done(s, ph->ctx)) return 1;
        const double left = deadline_ms - spsw__now_ms();
        int pr = s->tp.wait(&s->tp, left > 0 ? left : 0);
        if (pr < 0) return spsw__srv_fail(s, pr, "poll failed");
        if (pr == 0) return 0; /* deadline */
        spsw__rx_t rx;
        int g = s->tp.recv(&s->tp, &rx, "peer");
        if (g < 0) return spsw__srv_fail(s, g, "receive failed");
        if (g == 0) continue; /* dropped by the codec */
        int rc = dispatch(s, &rx, ph);
        spsw__rx_close(&rx);
        if (rc < 0) return rc;
    }
}

/* ---------------------------------------------------------------- in-situ hooks (insitu.h) */
void spsw__server_set_hooks(spsw_server_t *s, const spsw__server_hooks_t *h)
{
    if (s->hk.destroy && (!h || h->user != s->hk.user)) s->hk.destroy(s->hk.user);
    if (h) s->hk = *h;
    else memset(&s->hk, 0, sizeof s->hk);
}

int spsw__server_send_node(spsw_server_t *s, int i, const void *buf, size_t len, double deadline_ms)
{
    if (i < 0 || i >= s->nreg) return SPSW_EINVAL;
    return spsw__srv_send_to(s, i, buf, len, deadline_ms);
}

int spsw__server_nnodes(const spsw_server_t *s) { return s->nnodes; }
const spsw_allocator_t *spsw__server_alloc(const spsw_server_t *s) { return &s->alloc; }
uint64_t spsw__server_session(const spsw_server_t *s) { return s->session; }
void *spsw__server_hook_user(const spsw_server_t *s) { return s->hk.user; }
int spsw__server_frame_timeout(const spsw_server_t *s) { return s->frame_timeout_ms; }
int spsw__server_started(const spsw_server_t *s) { return s->started && !s->stopped; }
int spsw__server_node_live(const spsw_server_t *s, int i) { return i >= 0 && i < s->nreg && !s->nodes[i].vacant; }
spsw__net_t *spsw__server_net(spsw_server_t *s) { return &s->net; }
