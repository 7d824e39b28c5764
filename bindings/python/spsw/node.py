"""Run one spsw render node: ``python -m spsw.node --connect tcp://HOST:PORT``.

Exits 0 when the server sends STOP, 1 on an error (message on stderr)."""

import argparse
import sys


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m spsw.node", description=__doc__)
    ap.add_argument("--connect", required=True, help="the server's endpoint")
    ap.add_argument("--listen", default="tcp://127.0.0.1:*", help="peer endpoint to bind")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--server-timeout-ms", type=int, default=10000)
    ap.add_argument("--verbose", action="store_true", help="print the log lines on stderr")
    a = ap.parse_args(argv)
    # imported late on purpose: --help and argument errors work without libspsw
    import spsw

    def log(level, line):
        print("spsw.node: %s: %s" % (level, line), file=sys.stderr)
    try:
        with spsw.Node(a.connect, listen=a.listen, threads=a.threads,
                       server_timeout_ms=a.server_timeout_ms,
                       log=log if a.verbose else None) as n:
            n.run()
    except spsw.Error as e:
        print("spsw.node: %s" % e, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
