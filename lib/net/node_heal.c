/* The node's part in a cluster that heals (docs/PROTOCOL.md, "Replacing a
 * node"): RETARGET, the node this one sends its subtree's image to was
 * replaced and listens at a new endpoint. */
#include <stdio.h>
#include <string.h>

#include "node_internal.h"

int spsw__nd_on_retarget(spsw_node_t *n, const spsw__rx_t *rx)
{
    spsw__msg_retarget_t m;
    if (n->state == ST_REGISTERED) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", &rx->hdr, "RETARGET before ASSIGN");
        return 0;
    }
    if (spsw__dec_retarget(rx->payload, rx->plen, &n->net.lim, &m) != 0) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "bad RETARGET");
        return 0;
    }
    /* only the address changes, never the schedule or the session */
    if (m.session != n->as.session || m.target != n->as.target || m.target_kdnode != n->as.target_kdnode) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "RETARGET for another target or session");
        return 0;
    }
    if (spsw__nd_connect_target(n, m.endpoint) != 0)
        return spsw__nd_fail(n, SPSW_ENET, "cannot connect to the replaced node %d at %s", m.target, m.endpoint);
    snprintf(n->as.target_endpoint, sizeof n->as.target_endpoint, "%s", m.endpoint);
    spsw__log(&n->net, SPSW_LOG_INFO, "node %d was replaced: sending to %s", m.target, m.endpoint);
    return 0;
}

/* PARTIAL (in situ, the server allows partial frames): a rank is gone, so
 * the compositing tree has a hole; from now on this node sends its own
 * box's image straight to the server (which composites what it gets) and
 * merges nothing. */
int spsw__nd_on_partial(spsw_node_t *n, const spsw__rx_t *rx)
{
    uint64_t session;
    uint32_t gone;
    if (n->state != ST_READY) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", &rx->hdr, "PARTIAL before the node is ready");
        return 0;
    }
    if (spsw__dec_partial(rx->payload, rx->plen, &n->net.lim, &session, &gone) != 0 || session != n->as.session) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "bad PARTIAL");
        return 0;
    }
    if (n->as.target == -1 && n->as.nmerge == 0 && n->as.target_kdnode == n->as.leaf) return 0; /* already */
    for (uint32_t i = 0; i < n->as.nmerge; i++) n->pend[i].valid = 0; /* (buffers kept for reuse) */
    n->as.nmerge = 0;
    n->as.target = -1;
    n->as.target_kdnode = n->as.leaf;
    n->as.target_box = n->as.owned; /* its own box's image, to the server */
    spsw__log(&n->net, SPSW_LOG_WARN, "%u rank%s gone: partial frames, this node's image goes to the server", (unsigned)gone,
              gone == 1 ? "" : "s");
    return 0;
}
