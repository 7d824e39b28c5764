/* What the networked programs (spsw-server, spsw-node, spsw-insitu-server)
 * share: about security, which endpoints stay on this machine, and the
 * ephemeral CURVE key pair that `spsw-server --spawn` hands to the nodes it
 * starts through an inherited pipe (never the command line or the
 * environment; docs/PROTOCOL.md, "Security"); and the options' settings
 * applied to a server. */
#ifndef SPSW_CLI_NET_H
#define SPSW_CLI_NET_H

#include <stddef.h>

#include "cli_common.h"
#include "spsw_net.h"
#include "spsw_control.h"

/* 1 when ep stays on this machine: ipc://, inproc://, or tcp:// on
 * 127.x.x.x, [::1], localhost or the interface lo; 0 for anything else
 * (0.0.0.0, *, another address or interface: counted as reachable from
 * other machines). */
int spsw_cli_ep_local(const char *ep);

/* 1 when this libzmq has CURVE (zmq_has("curve")). */
int spsw_cli_have_curve(void);

/* The text of the refusal when ep would be reachable without
 * authentication, for PROG's options: "--bind EP" / "--listen EP". */
void spsw_cli_insecure_refusal(const char *what, const char *ep);

/* A pipe whose read end holds the key pair (two Z85 lines) and then EOF:
 * the write end is written and closed at once (82 bytes fit the pipe
 * buffer, so nothing blocks); the read end is close-on-exec, so only the
 * child that clears the flag (spsw_cli_pass_fd) inherits it.  Returns the
 * read end, or -1 (errno set). */
int spsw_cli_keys_pipe(const char pub[41], const char sec[41]);
/* In a forked child before exec: keep fd open across exec.  0 or -1. */
int spsw_cli_pass_fd(int fd);
/* Read the key pair from fd (as spsw_cli_keys_pipe writes it) and close
 * fd.  0, or -1 when the fd is not open or does not hold two keys. */
int spsw_cli_keys_from_fd(int fd, char pub[41], char sec[41]);

/* Connection files (spsw-insitu-server --connect-file, spsw-grayscott
 * --connect-file): line 1 the endpoint, line 2 "curve PUBLIC SECRET" (Z85)
 * when the server uses CURVE, written 0600 and renamed into place (the
 * file appears complete or not at all).  pub NULL: no keys line.  Reading:
 * pub and sec come back "" for a file without keys.  0 or -1. */
int spsw_cli_write_connect_file(const char *path, const char *endpoint, const char *pub, const char *sec);
int spsw_cli_read_connect_file(const char *path, char *endpoint, size_t eplen, char pub[41], char sec[41]);

/* Everything the options say about how the server's frames are rendered:
 * the transfer function tf, shading, early ray termination, mode, method
 * and step, crop and clip planes (spsw_cli_setup_renderer's counterpart). */
void spsw_cli_setup_server(const spsw_cli_t *c, spsw_server_t *s, const spsw_tf_t *tf);

/* The control channel of a program (--control EP, --control-file FILE;
 * docs/PROTOCOL.md "Control channel"): refuses an endpoint beyond loopback
 * without keys unless insecure; binds; prints "control ENDPOINT" on
 * stdout; writes FILE (the connection-file format: endpoint, then the
 * CURVE keys when pub is set; mode 0600).  prog names the program in
 * messages.  0, or the exit status (2 usage, 1 failure) with a message. */
int spsw_cli_control_check(const char *ep, const char *pub, int insecure); /* the refusal alone: 0 or 2 */
int spsw_cli_control_open(const char *prog, const char *ep, const char *pub, const char *sec, int insecure,
                          const char *file, spsw_control_t **out);
/* A viewer's transfer function as a table: over the program's range lo..hi
 * with SPSW_CONTROL_TF_PROGRAM_RANGE, else its own.  0 or < 0. */
int spsw_cli_control_tf(const spsw_control_request_t *r, const float *table, double lo, double hi, spsw_tf_t **out);
/* --compositing tree|swap|auto: the spsw_compositing_t into *out; -1 for
 * another word.  SPSW_CLI_COMPOSITING_HELP is the option's help text. */
int spsw_cli_parse_compositing(const char *v, int *out);
const char *spsw_cli_compositing_name(int c);
#define SPSW_CLI_COMPOSITING_HELP                                                                    \
    "tree (default): the paper's binary tree, the root sends the image; swap:\n"                      \
    "binary swap, every node composites a part at once and the server gathers\n"                      \
    "the pieces (the same image); auto: by image size and node count\n"                               \
    "(docs/BENCH.md, \"tree vs swap\")"

#endif
