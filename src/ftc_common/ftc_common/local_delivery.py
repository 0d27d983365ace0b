"""Intra-process delivery between the nodes of one process (what rclcpp's intra-process
communication does, which rclpy has not): ROS glue, no algorithm.

In a container (:mod:`ftc_common.container_node`) the stages hand their outputs to the next
stage through the middleware by default: a serialisation, a loopback hop and a
deserialisation per subscriber, in series along the chain path tracker -> observer -> fault
estimator -> SMC -> allocator -> gate, which is where a period's latency is spent. After
the nodes are built, :func:`link` reroutes every subscription of a node of the process to a
stage output published in the same process: the subscription is destroyed, and the
publisher's ``publish`` calls its callback with the message right after publishing it to
the middleware (which still carries it to every other process: the recorder, a viewer, the
simulator). So each node keeps its own name, parameters and topics, a bag records the same
messages, and a stage's inputs arrive complete at once, in the order they are computed.

What makes this safe: a stage output topic has no publisher outside the process that runs
its stage (the simulator refuses another graph's publishers on the loop's topics), and a
message is not changed once published (``StageNode`` republishes a copy when it holds), so
handing the same object to the local subscribers equals a delivery. The start-up handshake
is unchanged: the rerouted subscriptions no longer exist, so neither the node's match report
nor the ROS graph shows them. ``FTC_LOCAL_DELIVERY=0`` in the environment turns it off.

Deliveries are made in publication order, breadth first, as the middleware would make them: a
message published by a callback of an earlier delivery waits until every reader of the earlier
one has it. (Calling the readers depth first would let a stage that the first reader's chain
reaches next see the period after before the period itself, which it then drops as old: with
the simulator ahead of the stages, on the wall clock, that lost periods.)
"""
from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Iterable

ENV = "FTC_LOCAL_DELIVERY"


def enabled() -> bool:
    """False when ``FTC_LOCAL_DELIVERY=0`` (debugging: every message through the middleware)."""
    return os.environ.get(ENV, "1") != "0"


def stage_output_publishers(nodes: Iterable) -> dict[str, list]:
    """topic -> the rclpy publishers of the stage outputs the nodes publish (StageNode specs)."""
    out: dict[str, list] = {}
    for node in nodes:
        spec = getattr(node, "spec", None)
        pubs = getattr(node, "_pubs", None)
        if spec is None or pubs is None:
            continue
        for o in spec.outputs:
            if o.topic in pubs:
                out.setdefault(o.topic, []).append(pubs[o.topic])
    return out


def link(nodes: list) -> dict[str, int]:
    """Reroute the nodes' subscriptions to stage outputs published among them (module
    docstring); returns topic -> number of subscriptions rerouted. Call once, after every
    node is built and before spinning."""
    publishers = stage_output_publishers(nodes)
    callbacks: dict[str, list[Callable]] = {}
    for node in nodes:
        for sub in list(node.subscriptions):
            if sub.topic in publishers and not getattr(sub, "raw", False):
                callbacks.setdefault(sub.topic, []).append(sub.callback)
                node.destroy_subscription(sub)
    for topic, local in callbacks.items():
        for pub in publishers[topic]:
            pub.publish = _delivering(pub.publish, tuple(local))
    return {topic: len(local) for topic, local in callbacks.items()}


#: deliveries not yet made, in publication order (one process, one executor thread)
_pending: deque = deque()
_draining = False


def _delivering(publish: Callable, local: tuple[Callable, ...]) -> Callable:
    def deliver(msg) -> None:
        global _draining
        publish(msg)
        _pending.extend((callback, msg) for callback in local)
        if _draining:
            return          # a callback of an earlier delivery published: queued behind it
        _draining = True
        try:
            while _pending:
                callback, m = _pending.popleft()
                callback(m)
        except BaseException:
            _pending.clear()
            raise
        finally:
            _draining = False
    return deliver
