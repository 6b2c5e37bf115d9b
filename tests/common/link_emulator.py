#!/usr/bin/env python3
"""A netem stand-in: delays and drops the packets an NFQUEUE rule hands it.

This kernel has no netem qdisc (nor any other delaying qdisc), but it has
NFQUEUE: an iptables rule such as

    iptables -A OUTPUT -o VETH -j NFQUEUE --queue-num 0

hands every packet leaving VETH to this process, which holds it for --delay-ms
and then lets it go (or, with probability --loss-percent, drops it) -- what
`tc qdisc add dev VETH root netem delay 2ms loss 5%` does. Packets keep their
order (the delay is the same for all). Run it in the network namespace of the
rule (the queue is per namespace); without a listener the rule drops every
packet, so a helper that died shows as a dead link, never as a healthy one.

Prints `ready` once bound, and on SIGTERM or SIGINT one line of what it did:
`packets N delayed N dropped N hold_us p50 X p99 Y max Z` (the hold it really
applied, from receipt to verdict). Standard library only: raw netlink
(nfnetlink_queue).
"""

import argparse
import random
import select
import signal
import socket
import struct
import sys
import time
from collections import deque

NETLINK_NETFILTER = 12
NFNL_SUBSYS_QUEUE = 3
NFQNL_MSG_PACKET, NFQNL_MSG_VERDICT, NFQNL_MSG_CONFIG = 0, 1, 2
NFQA_CFG_CMD, NFQA_CFG_PARAMS = 1, 2
NFQNL_CFG_CMD_BIND = 1
NFQNL_COPY_META = 1
NFQA_PACKET_HDR, NFQA_VERDICT_HDR = 1, 2
NF_DROP, NF_ACCEPT = 0, 1
NLM_F_REQUEST, NLM_F_ACK = 1, 4
NLMSG_ERROR = 2
SOL_NETLINK, NETLINK_NO_ENOBUFS = 270, 5
# The last stretch before a packet is due is polled, not slept.
SPIN_S = 0.0004


def attr(kind, payload):
    """One netlink attribute, padded to 4 bytes."""
    length = 4 + len(payload)
    return struct.pack("=HH", length, kind) + payload + b"\0" * ((4 - length % 4) % 4)


def message(msg, queue, attrs, flags=NLM_F_REQUEST, seq=0):
    """One nfnetlink message of the queue subsystem: nlmsghdr, nfgenmsg, attrs."""
    body = struct.pack("=BBH", socket.AF_UNSPEC, 0, socket.htons(queue)) + attrs
    kind = (NFNL_SUBSYS_QUEUE << 8) | msg
    return struct.pack("=IHHII", 16 + len(body), kind, flags, seq, 0) + body


def configure(sock, queue, attrs, seq, early):
    """Sends one config request and waits for its ack (fails on a netlink
    error); packets queued meanwhile (the rule is in before we bind) are kept in
    `early` as (received, buffer)."""
    sock.send(message(NFQNL_MSG_CONFIG, queue, attrs, NLM_F_REQUEST | NLM_F_ACK, seq))
    while True:
        data = sock.recv(65536)
        _, kind, _, got_seq, _ = struct.unpack_from("=IHHII", data)
        if kind == NLMSG_ERROR and got_seq == seq:
            (err,) = struct.unpack_from("=i", data, 16)
            if err != 0:
                raise OSError(-err, f"nfnetlink_queue config: errno {-err}")
            return
        early.append((time.monotonic(), data))


def packet_id(data, offset):
    """The packet id of an NFQNL_MSG_PACKET at `offset`, or None."""
    length, kind = struct.unpack_from("=IH", data, offset)
    if kind != (NFNL_SUBSYS_QUEUE << 8) | NFQNL_MSG_PACKET:
        return None, length
    at = offset + 16 + 4
    end = offset + length
    while at + 4 <= end:
        alen, atype = struct.unpack_from("=HH", data, at)
        if alen < 4:
            break
        if (atype & 0x3FFF) == NFQA_PACKET_HDR:
            (pid,) = struct.unpack_from("!I", data, at + 4)
            return pid, length
        at += (alen + 3) & ~3
    return None, length


def percentile(sorted_values, q):
    if not sorted_values:
        return 0
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--queue", type=int, default=0, help="NFQUEUE number (default 0)")
    p.add_argument("--delay-ms", type=float, required=True, help="hold of every packet")
    p.add_argument("--loss-percent", type=float, default=0.0, help="share dropped")
    p.add_argument("--seed", type=int, default=1, help="of the drop decisions")
    args = p.parse_args()
    if not 0 <= args.loss_percent <= 100 or args.delay_ms < 0:
        p.error("--loss-percent is 0..100 and --delay-ms at least 0")

    sock = socket.socket(socket.AF_NETLINK, socket.SOCK_RAW, NETLINK_NETFILTER)
    sock.bind((0, 0))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    # A full receive buffer drops packets (the kernel counts them), never us.
    sock.setsockopt(SOL_NETLINK, NETLINK_NO_ENOBUFS, 1)
    early = []
    configure(sock, args.queue, attr(NFQA_CFG_CMD, struct.pack("!BBH", NFQNL_CFG_CMD_BIND, 0, 0)), 1, early)
    configure(sock, args.queue, attr(NFQA_CFG_PARAMS, struct.pack("!IB", 0, NFQNL_COPY_META) + b"\0" * 3), 2, early)

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    print("ready", flush=True)

    rng = random.Random(args.seed)
    delay = args.delay_ms / 1e3
    held = deque()  # (due, received, id, verdict)
    holds_us = []
    counts = {"packets": 0, "delayed": 0, "dropped": 0}

    def verdict(pid, v):
        sock.send(message(NFQNL_MSG_VERDICT, args.queue, attr(NFQA_VERDICT_HDR, struct.pack("!II", v, pid))))

    def take(received, data):
        """Holds every packet of one netlink read (or drops it)."""
        offset = 0
        while offset + 16 <= len(data):
            pid, length = packet_id(data, offset)
            offset += (length + 3) & ~3
            if length < 16:
                break
            if pid is None:
                continue
            counts["packets"] += 1
            drop = rng.random() * 100 < args.loss_percent
            counts["dropped" if drop else "delayed"] += 1
            held.append((received + delay, received, pid, NF_DROP if drop else NF_ACCEPT))

    for received, data in early:
        take(received, data)

    while not stop:
        now = time.monotonic()
        while held and held[0][0] <= now:
            _, received, pid, v = held.popleft()
            verdict(pid, v)
            if v == NF_ACCEPT:
                holds_us.append((time.monotonic() - received) * 1e6)
        # Sleep until shortly before the next packet is due, then poll: a
        # sleep's wake-up comes up to a few hundred microseconds late here.
        timeout = max(0.0, held[0][0] - time.monotonic() - SPIN_S) if held else 0.2
        ready, _, _ = select.select([sock], [], [], timeout)
        if ready:
            data = sock.recv(65536)
            take(time.monotonic(), data)

    for _, _, pid, v in held:
        verdict(pid, v)
    holds_us.sort()
    print(
        "packets {packets} delayed {delayed} dropped {dropped}".format(**counts)
        + " hold_us p50 {:.0f} p99 {:.0f} max {:.0f}".format(
            percentile(holds_us, 0.5), percentile(holds_us, 0.99), holds_us[-1] if holds_us else 0
        ),
        flush=True,
    )


if __name__ == "__main__":
    sys.exit(main())
