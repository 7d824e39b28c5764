/* spsw-net-inject: send hand-made bad messages to a spsw server or node.
 *
 *   spsw-net-inject ENDPOINT KIND...
 *
 * Environment: SPSW_INJECT_CURVE=KEY connects by CURVE with a random client key.
 * KIND: truncated | magic | version | unknown | oversize | length |
 *       multipart | fields | stale | empty | all.
 * Connects a DEALER socket (a ROUTER peer sees an ordinary client), sends
 * each message, waits until it is out and exits 0.  Used by the
 * integration tests; not installed. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <zmq.h>

#include "proto.h"
#include "spsw_net.h"

static void hdr(uint8_t *b, uint32_t magic, uint16_t ver, uint16_t type, uint32_t frame, int32_t sender,
                uint64_t len)
{
    spsw__hdr_t h = {magic, ver, type, frame, sender, len};
    spsw__hdr_write(b, &h);
}

static int send_kind(void *s, const char *k)
{
    uint8_t b[256];
    memset(b, 0x5a, sizeof b);
    if (!strcmp(k, "truncated")) {
        hdr(b, SPSW__MAGIC, SPSW_PROTOCOL_VERSION, SPSW__MSG_IMAGE, 1, 0, 0);
        return zmq_send(s, b, 10, 0);
    } else if (!strcmp(k, "magic")) {
        hdr(b, 0xdeadbeef, SPSW_PROTOCOL_VERSION, SPSW__MSG_READY, 0, 0, 0);
        return zmq_send(s, b, SPSW__HDR_SIZE, 0);
    } else if (!strcmp(k, "version")) {
        hdr(b, SPSW__MAGIC, 99, SPSW__MSG_READY, 0, 0, 0);
        return zmq_send(s, b, SPSW__HDR_SIZE, 0);
    } else if (!strcmp(k, "unknown")) {
        hdr(b, SPSW__MAGIC, SPSW_PROTOCOL_VERSION, 999, 0, 0, 0);
        return zmq_send(s, b, SPSW__HDR_SIZE, 0);
    } else if (!strcmp(k, "oversize")) {
        hdr(b, SPSW__MAGIC, SPSW_PROTOCOL_VERSION, SPSW__MSG_IMAGE, 1, 0, (uint64_t)1 << 40);
        return zmq_send(s, b, SPSW__HDR_SIZE + 20, 0);
    } else if (!strcmp(k, "length")) {
        hdr(b, SPSW__MAGIC, SPSW_PROTOCOL_VERSION, SPSW__MSG_IMAGE, 1, 0, 100);
        return zmq_send(s, b, SPSW__HDR_SIZE + 10, 0);
    } else if (!strcmp(k, "multipart")) {
        hdr(b, SPSW__MAGIC, SPSW_PROTOCOL_VERSION, SPSW__MSG_READY, 0, 0, 0);
        if (zmq_send(s, b, SPSW__HDR_SIZE, ZMQ_SNDMORE) < 0) return -1;
        return zmq_send(s, b, 7, 0);
    } else if (!strcmp(k, "fields")) {
        /* a REGISTER / IMAGE whose payload is garbage of the declared length */
        hdr(b, SPSW__MAGIC, SPSW_PROTOCOL_VERSION, SPSW__MSG_REGISTER, 0, SPSW__SENDER_NONE, 40);
        if (zmq_send(s, b, SPSW__HDR_SIZE + 40, 0) < 0) return -1;
        hdr(b, SPSW__MAGIC, SPSW_PROTOCOL_VERSION, SPSW__MSG_IMAGE, 1, 0, 40);
        return zmq_send(s, b, SPSW__HDR_SIZE + 40, 0);
    } else if (!strcmp(k, "stale")) {
        /* a well-formed empty IMAGE for frame 1 from "node 1" about kd node 2 */
        spsw__wbuf_t w;
        spsw__wbuf_fixed(&w, b, sizeof b);
        spsw_plane_t p;
        memset(&p, 0, sizeof p);
        spsw__enc_image(&w, 1, 1, 2, &p);
        return zmq_send(s, b, w.len, 0);
    } else if (!strcmp(k, "empty")) {
        return zmq_send(s, b, 0, 0);
    }
    fprintf(stderr, "spsw-net-inject: unknown kind '%s'\n", k);
    return -2;
}

int main(int argc, char **argv)
{
    if (argc < 3) {
        fprintf(stderr, "usage: spsw-net-inject ENDPOINT KIND...\n");
        return 2;
    }
    void *ctx = zmq_ctx_new();
    void *s = zmq_socket(ctx, ZMQ_DEALER);
    int linger = 2000;
    zmq_setsockopt(s, ZMQ_LINGER, &linger, sizeof linger);
    /* SPSW_INJECT_CURVE=<server public key>: connect by CURVE with a fresh
     * (not allowed) client key pair. */
    const char *ck = getenv("SPSW_INJECT_CURVE");
    if (ck && strlen(ck) == 40) {
        char pub[41], sec[41];
        zmq_curve_keypair(pub, sec);
        zmq_setsockopt(s, ZMQ_CURVE_SERVERKEY, ck, 40);
        zmq_setsockopt(s, ZMQ_CURVE_PUBLICKEY, pub, 40);
        zmq_setsockopt(s, ZMQ_CURVE_SECRETKEY, sec, 40);
    }
    if (zmq_connect(s, argv[1]) != 0) {
        fprintf(stderr, "spsw-net-inject: cannot connect to %s: %s\n", argv[1], zmq_strerror(zmq_errno()));
        return 1;
    }
    static const char *all[] = {"truncated", "magic", "version", "unknown", "oversize",
                                "length",    "multipart", "fields", "stale", "empty"};
    int rc = 0;
    for (int i = 2; i < argc && rc == 0; i++) {
        if (!strcmp(argv[i], "all")) {
            for (size_t k = 0; k < sizeof all / sizeof all[0] && rc == 0; k++)
                if (send_kind(s, all[k]) < 0) rc = 1;
        } else if (send_kind(s, argv[i]) < 0) {
            rc = 1;
        }
    }
    struct timespec ts = {0, 300 * 1000 * 1000};
    nanosleep(&ts, NULL);
    zmq_close(s);
    zmq_ctx_term(ctx);
    return rc;
}
