"""Every ftc_msgs type crosses the real middleware (Fast DDS) between two nodes unchanged."""
from __future__ import annotations

import time

from msg_samples import differences, filled, ftc_message_names, message_class


def test_every_message_type_is_exchanged_field_by_field(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    names = ftc_message_names()
    assert len(names) >= 11  # the interfaces issue 2 asks for, plus WheelValues
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    talker = Node("msg_talker", context=ros_context)
    listener = Node("msg_listener", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(talker)
    executor.add_node(listener)
    received: dict[str, object] = {}
    pubs, sent = {}, {}
    try:
        for i, name in enumerate(names):
            cls = message_class(name)
            topic = f"/test_msgs/{cls.__name__.lower()}"
            listener.create_subscription(cls, topic, lambda m, n=name: received.setdefault(n, m), qos)
            pubs[name] = talker.create_publisher(cls, topic, qos)
            sent[name] = filled(cls, seed=i + 1)
        # Publish only once discovery has matched each pair, so the first message is not lost
        # (as rclpy's own test_wait_for_message does); bounded by a deadline.
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and any(p.get_subscription_count() == 0 for p in pubs.values()):
            executor.spin_once(timeout_sec=0.05)
        for name, pub in pubs.items():
            pub.publish(sent[name])
        while time.monotonic() < deadline and len(received) < len(names):
            executor.spin_once(timeout_sec=0.05)
        assert sorted(received) == names, f"not received: {sorted(set(names) - set(received))}"
        for name in names:
            assert differences(sent[name], received[name]) == [], name
            assert sent[name] == received[name]
    finally:
        executor.shutdown()
        talker.destroy_node()
        listener.destroy_node()


def test_fault_injection_service_round_trip(ros_context):
    from ftc_msgs.srv import InjectFault
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    server = Node("inject_server", context=ros_context)
    client_node = Node("inject_client", context=ros_context)
    seen = []

    def handle(request, response):
        seen.append(request)
        response.accepted = request.kind == "front_steer_gain"
        response.message = f"{request.kind} on {request.target} x{request.magnitude}"
        return response

    server.create_service(InjectFault, "/test/inject", handle)
    client = client_node.create_client(InjectFault, "/test/inject")
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(server)
    executor.add_node(client_node)
    try:
        deadline = time.monotonic() + 10.0
        while not client.service_is_ready() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        request = filled(InjectFault.Request, seed=3)
        request.kind = "front_steer_gain"
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done()
        assert future.result().accepted is True
        assert differences(request, seen[0]) == []
    finally:
        executor.shutdown()
        server.destroy_node()
        client_node.destroy_node()
