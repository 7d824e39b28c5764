/* In situ: a simulation rank renders its block in place; the server
 * schedules frames on simulation steps (docs/INSITU.md, docs/PROTOCOL.md
 * "In-situ extension").
 *
 * Node side: spsw_insitu_t wraps an in-situ spsw_node_t over the caller's
 * array (no copy).  Every K steps it sends STEP {step, K, min/max}.  A FRAME
 * comes with an AT_STEP {T} just before it; the node holds the FRAME until
 * the simulation's first step >= T and renders it in that spsw_insitu_step
 * call (so every rank renders the same step), or refuses it (STEP with
 * MISSED, then ERROR) when that step has already passed here.
 *
 * Server side: spsw_server_render_step chooses T = max(min_step, newest step
 * reported by all ranks + lead*K), sends AT_STEP before the FRAME (a hook
 * in spsw_server_render_frame) and collects the STEP messages. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "insitu.h"

#define REPORT_MIN_MS 5.0 /* plain reports at most this often */
#define MAX_EXTRAPOLATE_MS 250.0 /* the server extrapolates a report's step at most this far */


/* ======================================================================== */
/* Node side                                                                 */
/* ======================================================================== */
struct spsw_insitu {
    spsw_node_t *node;
    spsw_volume_t *vol;
    spsw_allocator_t alloc; /* all zero: malloc/free */
    int every, stall_ms, report_range;
    ptrdiff_t clip_off; /* bytes from the caller's data to the first voxel inside the domain */
    uint64_t cur, prev;
    int have_cur, have_prev;
    double t_cur, t_report; /* when step cur was attached; when the last plain report went out */
    int have_at;
    uint32_t at_frame;
    uint64_t at_step;
    int stopped, failed;
    spsw__wbuf_t w;
    spsw_insitu_stats_t st;
    spsw__halo_t *halo;  /* the halo exchange (HALO_PLAN), NULL: none */
    double until;        /* end of this call's budget (0: none yet) */
};

SPSW_API void spsw_insitu_opts_default(spsw_insitu_opts_t *o)
{
    if (!o) return;
    memset(o, 0, sizeof *o);
    spsw_node_opts_default(&o->node);
    o->every = 1;
    o->stall_ms = 50;
    o->report_range = 1;
}

static int send_step(spsw_insitu_t *in, uint32_t frame, uint32_t flags)
{
    double vmin = 0, vmax = 0;
    if (in->report_range && (flags & (SPSW__STEPF_END | SPSW__STEPF_MISSED)) == 0 &&
        spsw_volume_minmax(in->vol, &vmin, &vmax) == 0)
        flags |= SPSW__STEPF_RANGE;
    in->w.len = 0;
    const spsw__msg_step_t sm = {in->cur, (uint32_t)in->every, flags, in->t_cur, vmin, vmax};
    spsw__enc_step(&in->w, frame, spsw_node_index(in->node), &sm);
    if (in->w.err) return in->w.err;
    /* a plain report is never waited for (the next one supersedes it); the
     * flagged ones (RENDERED, MISSED, END) wait up to stall_ms */
    spsw__node_set_send_timeout(in->node, flags & ~SPSW__STEPF_RANGE ? in->stall_ms : 0);
    int rc = spsw__node_send_server(in->node, in->w.p, in->w.len);
    spsw__node_set_send_timeout(in->node, in->stall_ms);
    if (rc == 0) in->st.reports_sent++;
    else in->st.reports_dropped++;
    return rc;
}

/* AT_STEP from the server: the step at which to render the next FRAME;
 * HALO_PLAN: the slabs this rank exchanges. */
static int node_rx(void *user, const spsw__rx_t *rx)
{
    spsw_insitu_t *in = user;
    if (rx->hdr.type == SPSW__MSG_HALO_PLAN) {
        int rc = spsw__halo_on_plan(&in->halo, in->node, in->vol, rx);
        if (rc < 0) in->failed = rc;
        return 1;
    }
    if (rx->hdr.type != SPSW__MSG_AT_STEP) return 0;
    uint64_t t;
    if (spsw__dec_at_step(rx->payload, rx->plen, &t) != SPSW__OK || rx->hdr.frame == 0) {
        spsw__drop(spsw__node_net(in->node), SPSW__R_FIELDS, "server", &rx->hdr, "bad AT_STEP");
        return 1;
    }
    in->have_at = 1;
    in->at_frame = rx->hdr.frame;
    in->at_step = t;
    return 1;
}

/* Peer messages other than images: the neighbours' halo slabs. */
static int node_peer(void *user, const spsw__rx_t *rx, const char *from)
{
    spsw_insitu_t *in = user;
    if (rx->hdr.type == SPSW__MSG_HALO) return spsw__halo_on_msg(in->halo, in->node, rx, from);
    spsw__drop(spsw__node_net(in->node), SPSW__DROP_UNEXPECTED, from, &rx->hdr, "not a peer message");
    return 0;
}

/* Frame `frame` is to be rendered at the current step: the halo slabs of
 * this step first (within the call's budget).  0: render; < 0 with msg:
 * the frame is skipped (reported as missed when the server scheduled it). */
static int halo_ready(spsw_insitu_t *in, uint32_t frame, int scheduled, char *msg, size_t cap)
{
    const double until = in->until > 0 ? in->until : spsw__now_ms() + in->stall_ms;
    int rc = spsw__halo_exchange(in->halo, in->node, in->cur, until, msg, cap);
    if (rc == 0) {
        if (scheduled) {
            send_step(in, frame, SPSW__STEPF_RENDERED);
            in->st.frames_rendered++;
        }
        return 0;
    }
    in->st.halo_late++;
    if (scheduled) {
        send_step(in, frame, SPSW__STEPF_MISSED);
        in->st.frames_missed++;
    }
    return rc;
}

/* 1 when the data attached now is the first step >= t (render now). */
static int is_first_at_or_after(const spsw_insitu_t *in, uint64_t t)
{
    return in->have_cur && in->cur >= t && (!in->have_prev || in->prev < t);
}

static int node_gate(void *user, uint32_t frame, char *msg, size_t cap)
{
    spsw_insitu_t *in = user;
    if (!in->have_at || in->at_frame != frame) /* plain server: render on arrival */
        return halo_ready(in, frame, 0, msg, cap);
    uint64_t t = in->at_step;
    if (is_first_at_or_after(in, t)) return halo_ready(in, frame, 1, msg, cap);
    if (in->have_cur && in->cur >= t) {
        send_step(in, frame, SPSW__STEPF_MISSED);
        in->st.frames_missed++;
        snprintf(msg, cap, "in situ: frame %u was scheduled for step %llu, which this rank has passed "
                 "(it is at step %llu)", (unsigned)frame, (unsigned long long)t,
                 (unsigned long long)in->cur);
        return SPSW_ESTATE;
    }
    return 1; /* hold until the simulation gets there */
}

SPSW_API int spsw_insitu_create(spsw_insitu_t **out, const spsw_insitu_opts_t *o,
                                const spsw_insitu_block_t *b, char *err, size_t errlen)
{
    if (err && errlen) err[0] = '\0';
    if (!out || !o || !b || !b->data) return SPSW_EINVAL;
    *out = NULL;
#define BAD(...)                                           \
    do {                                                   \
        if (err) snprintf(err, errlen, __VA_ARGS__);       \
        return SPSW_EINVAL;                                \
    } while (0)
    if (o->every < 1) BAD("every must be >= 1");
    if (o->stall_ms < 0) BAD("stall_ms must be >= 0");
    size_t vs = spsw_dtype_size(b->dtype);
    if (vs == 0) BAD("unknown dtype %d", (int)b->dtype);
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = b->dtype;
    ptrdiff_t packed = (ptrdiff_t)vs, off = 0;
    spsw_box_t owned;
    for (int k = 0; k < 3; k++) {
        if (b->domain[k] < 2) BAD("domain[%d] = %d (>= 2 needed)", k, b->domain[k]);
        if (b->owned_lo[k] < 0 || b->owned_hi[k] > b->domain[k] || b->owned_lo[k] >= b->owned_hi[k])
            BAD("owned range [%d,%d) on axis %d is empty or outside the domain 0..%d", b->owned_lo[k],
                b->owned_hi[k], k, b->domain[k]);
        if (b->halo_lo[k] < 0 || b->halo_hi[k] < 0) BAD("negative halo on axis %d", k);
        int alo = b->owned_lo[k] - b->halo_lo[k], ahi = b->owned_hi[k] + b->halo_hi[k];
        ptrdiff_t stride = b->strides[k] ? b->strides[k] : packed;
        packed *= (ptrdiff_t)(ahi - alo);
        int clo = alo < 0 ? 0 : alo, chi = ahi > b->domain[k] ? b->domain[k] : ahi;
        off += (ptrdiff_t)(clo - alo) * stride;
        d.dims[k] = chi - clo;
        d.offset[k] = clo;
        d.strides[k] = stride;
        d.domain[k] = b->domain[k];
        d.spacing[k] = b->spacing[k];
        owned.lo[k] = b->owned_lo[k];
        owned.hi[k] = b->owned_hi[k];
    }
#undef BAD
    const spsw_allocator_t *al = o->node.alloc;
    spsw_insitu_t *in = spsw__calloc(al, 1, sizeof *in);
    if (!in) return SPSW_ENOMEM;
    spsw__alloc_copy(&in->alloc, al);
    in->every = o->every;
    in->stall_ms = o->stall_ms;
    in->report_range = o->report_range;
    in->clip_off = off;
    spsw__wbuf_init(&in->w, spsw__alloc_or_null(&in->alloc));
    d.data = (const uint8_t *)b->data + off;
    int rc = spsw_volume_create(&in->vol, &d, al);
    if (rc) {
        if (err) snprintf(err, errlen, "cannot wrap the block: %s", spsw_strerror(rc));
        spsw_insitu_destroy(in);
        return rc;
    }
    rc = spsw_node_create_insitu(&in->node, &o->node, in->vol, &owned, err, errlen);
    if (rc) {
        spsw_insitu_destroy(in);
        return rc;
    }
    spsw__node_hooks_t h = {in, node_rx, node_gate, node_peer};
    spsw__node_set_hooks(in->node, &h);
    spsw__node_set_send_timeout(in->node, in->stall_ms);
    *out = in;
    return 0;
}

SPSW_API void spsw_insitu_destroy(spsw_insitu_t *in)
{
    if (!in) return;
    if (in->node && !in->stopped && !in->failed && spsw__node_ready(in->node)) {
        spsw__node_set_send_timeout(in->node, in->stall_ms);
        send_step(in, 0, SPSW__STEPF_END); /* first: the server reads it before the ERROR below */
        spsw__node_fail_held(in->node, SPSW_ESTATE, "in situ: the simulation ended before the frame's step");
    }
    spsw__halo_destroy(in->halo, in->node);
    spsw_node_destroy(in->node);
    spsw_volume_destroy(in->vol);
    spsw__wbuf_free(&in->w);
    spsw_allocator_t a = in->alloc;
    spsw__free(&a, in);
}

SPSW_API spsw_node_t *spsw_insitu_node(spsw_insitu_t *in) { return in ? in->node : NULL; }

SPSW_API int spsw_insitu_get_stats(const spsw_insitu_t *in, spsw_insitu_stats_t *st)
{
    if (!in || !st) return SPSW_EINVAL;
    *st = in->st;
    spsw__halo_stats(in->halo, &st->halo_bytes_sent, &st->halo_bytes_received, &st->halo_stage_bytes);
    return 0;
}

/* spsw_node_poll with the node's sends bounded; 0, STOPPED or an error. */
static int poll_node(spsw_insitu_t *in, int timeout_ms)
{
    if (in->stopped) return SPSW_INSITU_STOPPED;
    if (in->failed) return in->failed;
    spsw__node_set_send_timeout(in->node, in->stall_ms);
    int rc = spsw_node_poll(in->node, timeout_ms);
    if (rc == 1) {
        in->stopped = 1;
        return SPSW_INSITU_STOPPED;
    }
    if (rc < 0) in->failed = rc;
    return rc;
}

SPSW_API int spsw_insitu_step(spsw_insitu_t *in, uint64_t step, const void *data)
{
    if (!in) return SPSW_EINVAL;
    if (in->have_cur && step <= in->cur) return SPSW_EINVAL; /* steps must increase */
    double t0 = spsw__now_ms();
    /* a new step is new data, whether in a new array or written in place */
    int src = data ? spsw_volume_set_data(in->vol, (const uint8_t *)data + in->clip_off)
                   : spsw_volume_touch(in->vol);
    if (src) return src;
    in->prev = in->cur;
    in->have_prev = in->have_cur;
    in->cur = step;
    in->have_cur = 1;
    in->t_cur = t0;
    in->st.steps++;
    int rendered = 0;
    /* every send of this call, and the wait for halo slabs, share one budget of stall_ms */
    in->until = t0 + in->stall_ms;
    spsw__node_set_send_until(in->node, in->until);
    uint64_t before = in->st.frames_rendered;
    /* 1. what arrived since the last step (a FRAME for this step is rendered here) */
    int rc = poll_node(in, 0);
    /* 2. a held frame whose step has come */
    uint32_t hf;
    if (rc == 0 && spsw__node_held(in->node, &hf)) {
        if (in->have_at && in->at_frame == hf && is_first_at_or_after(in, in->at_step)) {
            char msg[512] = "";
            spsw__node_set_send_timeout(in->node, in->stall_ms);
            if (halo_ready(in, hf, 1, msg, sizeof msg) == 0) rc = spsw__node_render_held(in->node);
            else spsw__node_fail_held(in->node, SPSW_ETIMEOUT, msg);
        }
    }
    if (in->st.frames_rendered != before) rendered = 1;
    /* 3. the report of this step */
    if (rc == 0 && spsw__node_ready(in->node) &&
        ((step % (uint64_t)in->every == 0 && t0 - in->t_report >= REPORT_MIN_MS) || in->st.reports_sent == 0)) {
        send_step(in, 0, 0); /* a full queue drops it at once: counted */
        in->t_report = t0;
    }
    /* 4. merges of images that came in meanwhile */
    if (rc == 0) rc = poll_node(in, 0);
    spsw__node_set_send_until(in->node, 0);
    in->until = 0;
    double dt = spsw__now_ms() - t0;
    if (dt > in->st.max_call_ms) in->st.max_call_ms = dt;
    if (rc < 0) return rc;
    /* a step rendered in the same call that saw STOP says so: STOPPED is
     * sticky and the next call reports it */
    if (rendered) return SPSW_INSITU_RENDERED;
    return rc == SPSW_INSITU_STOPPED ? rc : 0;
}

SPSW_API int spsw_insitu_poll(spsw_insitu_t *in, int timeout_ms)
{
    if (!in) return SPSW_EINVAL;
    uint64_t before = in->st.frames_rendered;
    int rc = poll_node(in, timeout_ms);
    if (rc < 0) return rc;
    if (in->st.frames_rendered != before) return SPSW_INSITU_RENDERED;
    return rc;
}

/* ======================================================================== */
/* Server side                                                               */
/* ======================================================================== */
typedef struct ins_node {
    int have;            /* reported at least once */
    uint64_t step;       /* newest reported step */
    uint32_t every;
    int have_range;
    double vmin, vmax;
    int ended;
    uint32_t rendered_frame, missed_frame;
    uint64_t rendered_step;
    double t_node;       /* the node's clock at the newest reported step */
    double min_off;      /* min over reports of (arrival on our clock - t_node): clock offset
                            plus the fastest delivery; arrival - t_node - min_off = queueing */
    double rate;         /* steps per ms of the node's clock, smoothed (0: unknown) */
    uint64_t ref_step;   /* rate reference point (>= 20 ms older) */
    double ref_t;
} ins_node_t;

typedef struct ins_srv {
    spsw_allocator_t alloc; /* the server's */
    spsw_server_t *s;
    int n;
    ins_node_t *nd;
    uint64_t at_step;
    int lead, lead0;
    double lead_ms;      /* wall-clock lead, from the ranks' step rate */
    int ok_run;          /* frames in a row without a skip */
    uint64_t skipped;
    int armed; /* pre_frame sends AT_STEP only for spsw_server_render_step */
    uint32_t cur_frame; /* the frame id pre_frame saw */
} ins_srv_t;

static int srv_rx(void *user, int i, const spsw__rx_t *rx)
{
    ins_srv_t *is = user;
    if (rx->hdr.type != SPSW__MSG_STEP) return 0;
    spsw__net_t *net = spsw__server_net(is->s);
    char from[32];
    snprintf(from, sizeof from, "node %d", i);
    spsw__msg_step_t sm;
    if (spsw__dec_step(rx->payload, rx->plen, &sm) != SPSW__OK || i < 0 || i >= is->n) {
        spsw__drop(net, SPSW__R_FIELDS, from, &rx->hdr, "bad STEP");
        return 1;
    }
    const uint64_t step = sm.step;
    const uint32_t every = sm.every, flags = sm.flags;
    const double tn = sm.t_ms, vmin = sm.vmin, vmax = sm.vmax;
    ins_node_t *nd = &is->nd[i];
    double off = spsw__now_ms() - tn;
    if (!nd->have || off < nd->min_off) nd->min_off = off;
    if (!nd->have) {
        nd->ref_step = step;
        nd->ref_t = tn;
    } else if (step > nd->ref_step && tn - nd->ref_t >= 20) {
        double inst = (double)(step - nd->ref_step) / (tn - nd->ref_t);
        nd->rate = nd->rate > 0 ? 0.5 * nd->rate + 0.5 * inst : inst;
        nd->ref_step = step;
        nd->ref_t = tn;
    }
    if (!nd->have || step > nd->step) {
        nd->t_node = tn;
        nd->step = step;
        nd->have = 1;
    }
    nd->every = every;
    if (flags & SPSW__STEPF_RANGE) {
        nd->have_range = 1;
        nd->vmin = vmin;
        nd->vmax = vmax;
    }
    if (flags & SPSW__STEPF_END) nd->ended = 1;
    if (flags & SPSW__STEPF_RENDERED) {
        nd->rendered_frame = rx->hdr.frame;
        nd->rendered_step = step;
    }
    if (flags & SPSW__STEPF_MISSED) nd->missed_frame = rx->hdr.frame;
    return 1;
}

static int srv_pre_frame(void *user, uint32_t frame)
{
    ins_srv_t *is = user;
    if (!is->armed) return 0;
    is->cur_frame = frame;
    uint8_t buf[SPSW__HDR_SIZE + 8];
    spsw__wbuf_t w;
    spsw__wbuf_fixed(&w, buf, sizeof buf);
    spsw__enc_at_step(&w, frame, is->at_step);
    if (w.err) return w.err;
    double deadline = spsw__now_ms() + 1000;
    for (int i = 0; i < is->n; i++) {
        if (!spsw__server_node_live(is->s, i)) continue; /* a rank gone (partial frames) */
        int rc = spsw__server_send_node(is->s, i, w.p, w.len, deadline);
        if (rc) return rc;
    }
    return 0;
}

static void srv_destroy(void *user)
{
    ins_srv_t *is = user;
    spsw_allocator_t a = is->alloc;
    spsw__free(&a, is->nd);
    spsw__free(&a, is);
}

SPSW_API int spsw_server_insitu_enable(spsw_server_t *s, int lead)
{
    if (!s || lead < 0 || lead > 64) return SPSW_EINVAL;
    if (spsw__server_started(s)) return SPSW_ESTATE;
    if (spsw__server_hook_user(s)) return SPSW_ESTATE; /* already enabled */
    const spsw_allocator_t *al = spsw__server_alloc(s); /* the server's allocator */
    ins_srv_t *is = spsw__calloc(al, 1, sizeof *is);
    if (!is) return SPSW_ENOMEM;
    spsw__alloc_copy(&is->alloc, al);
    is->s = s;
    is->n = spsw__server_nnodes(s);
    is->nd = spsw__calloc(al, (size_t)is->n, sizeof *is->nd);
    if (!is->nd) {
        spsw__free(al, is);
        return SPSW_ENOMEM;
    }
    is->lead = is->lead0 = lead ? lead : 2;
    is->lead_ms = 50;
    spsw__server_hooks_t h = {is, srv_rx, srv_pre_frame, srv_destroy};
    spsw__server_set_hooks(s, &h);
    return 0;
}

static int range_of(const ins_srv_t *is, double *vmin, double *vmax)
{
    int have = 0;
    for (int i = 0; i < is->n; i++) {
        if (!is->nd[i].have_range) continue;
        if (!have || is->nd[i].vmin < *vmin) *vmin = is->nd[i].vmin;
        if (!have || is->nd[i].vmax > *vmax) *vmax = is->nd[i].vmax;
        have = 1;
    }
    return have;
}

SPSW_API int spsw_server_insitu_range(const spsw_server_t *s, double *vmin, double *vmax)
{
    if (!s || !vmin || !vmax) return SPSW_EINVAL;
    const ins_srv_t *is = spsw__server_hook_user(s);
    if (!is) return SPSW_ESTATE;
    return range_of(is, vmin, vmax) ? 0 : SPSW_ESTATE;
}

static int any_ended(const ins_srv_t *is)
{
    for (int i = 0; i < is->n; i++)
        if (is->nd[i].ended) return 1;
    return 0;
}

/* Step 1: the newest reports (wait for a first one from every rank).
 * 0, 1 (a rank ended) or a status. */
static int step_reports(spsw_server_t *s, const ins_srv_t *is)
{
    double deadline = spsw__now_ms() + spsw__server_frame_timeout(s);
    int rc = spsw_server_poll(s, 0);
    for (;;) {
        if (rc < 0) return rc;
        if (any_ended(is)) return 1;
        int all = 1;
        for (int i = 0; i < is->n; i++) all &= is->nd[i].have || !spsw__server_node_live(s, i);
        if (all) return 0;
        if (spsw__now_ms() >= deadline) return SPSW_ETIMEOUT;
        rc = spsw_server_poll(s, 20);
    }
}

/* Step 2: the step to show, a multiple of K, at least lead report periods
 * ahead of the newest report and ahead of where the ranks will be after
 * lead_ms at their reported pace; *oldest is the oldest report. */
static uint64_t step_schedule(const ins_srv_t *is, uint64_t min_step, uint64_t *oldest)
{
    uint64_t newest = 0;
    uint32_t every = 1;
    double now = spsw__now_ms(), est = 0;
    *oldest = UINT64_MAX;
    for (int i = 0; i < is->n; i++) {
        const ins_node_t *nd = &is->nd[i];
        if (!spsw__server_node_live(is->s, i)) continue; /* a rank gone (partial frames) */
        if (nd->step > newest) newest = nd->step;
        if (nd->step < *oldest) *oldest = nd->step;
        if (nd->every > every) every = nd->every;
        /* where the rank is now (its clock is about now - min_off) and
         * lead_ms later, at its reported pace */
        double age = now - nd->min_off - nd->t_node;
        if (age < 0) age = 0;
        if (age > MAX_EXTRAPOLATE_MS) age = MAX_EXTRAPOLATE_MS; /* old news: let a miss tell */
        double e = (double)nd->step + nd->rate * (age + is->lead_ms);
        if (e > est) est = e;
    }
    uint64_t t = (newest / every + (uint64_t)is->lead) * every;
    if (est < 1e18 && (uint64_t)est >= t) t = ((uint64_t)est / every + 1) * every;
    return t < min_step ? min_step : t;
}

/* A failed frame: a rank that missed the step makes it a skipped frame (2)
 * with a longer lead; an END right behind the failure ends the run (1). */
static int step_failed(spsw_server_t *s, ins_srv_t *is, uint32_t fr, int rc, spsw_server_step_info_t *info)
{
    int missed = 0;
    for (int i = 0; i < is->n; i++)
        if (fr != 0 && is->nd[i].missed_frame == fr) missed = 1;
    if (missed) {
        is->skipped++;
        is->ok_run = 0;
        is->lead = is->lead * 2 > 64 ? 64 : is->lead * 2;
        is->lead_ms = is->lead_ms * 2 > 5000 ? 5000 : is->lead_ms * 2;
        if (info) {
            info->lead = is->lead;
            info->skipped = is->skipped;
        }
        return 2;
    }
    spsw_server_poll(s, 0);
    if (any_ended(is)) return 1;
    return rc;
}

/* Step 3, consistency: every rank that said which step it rendered (a
 * report may be dropped on a full queue) rendered the same one: *shown. */
static int step_shown(spsw_server_t *s, const ins_srv_t *is, uint32_t fr, uint64_t *shown)
{
    int said = 0;
    for (int i = 0; i < is->n; i++) {
        if (is->nd[i].rendered_frame != fr) continue;
        if (said && is->nd[i].rendered_step != *shown) {
            spsw__log(spsw__server_net(s), SPSW_LOG_ERROR, "in situ: frame %u: ranks rendered different steps",
                      (unsigned)fr);
            return SPSW_EPROTO;
        }
        *shown = is->nd[i].rendered_step;
        said = 1;
    }
    return 0;
}

SPSW_API int spsw_server_render_step(spsw_server_t *s, const spsw_camera_t *cam, const float bg[4],
                                     uint8_t *rgba8, size_t stride, uint64_t min_step,
                                     spsw_server_step_info_t *info, spsw_server_frame_stats_t *st)
{
    if (!s || !cam || !rgba8) return SPSW_EINVAL;
    ins_srv_t *is = spsw__server_hook_user(s);
    if (!is || !spsw__server_started(s)) return SPSW_ESTATE;
    if (info) memset(info, 0, sizeof *info);
    int rc = step_reports(s, is);
    if (rc != 0) return rc;
    uint64_t oldest;
    const uint64_t t = step_schedule(is, min_step, &oldest);
    is->at_step = t;
    is->armed = 1;
    is->cur_frame = 0;
    spsw_server_frame_stats_t fst;
    rc = spsw_server_render_frame(s, cam, bg, rgba8, stride, &fst);
    is->armed = 0;
    uint32_t fr = is->cur_frame;
    if (info) {
        info->reported_step = oldest;
        info->have_range = range_of(is, &info->vmin, &info->vmax);
    }
    if (rc < 0) return step_failed(s, is, fr, rc, info);
    uint64_t shown = t;
    rc = step_shown(s, is, fr, &shown);
    if (rc < 0) return rc;
    if (++is->ok_run >= 4) { /* latency recovered: come back towards the defaults */
        is->ok_run = 0;
        if (is->lead > is->lead0) is->lead--;
        if (is->lead_ms > 50) is->lead_ms *= 0.8;
    }
    if (info) {
        info->step = shown;
        info->lead = is->lead;
        info->skipped = is->skipped;
    }
    if (st) *st = fst;
    return 0;
}
