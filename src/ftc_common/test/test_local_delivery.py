"""ftc_common.local_delivery on stand-in nodes: which subscriptions are rerouted, and what a
rerouted publisher does. (The real container runs it in every grouped graph run: the
multi-process runs of tests/test_cli.py and tests/test_supervision.py equal the in-process
ones.)"""
from __future__ import annotations

from types import SimpleNamespace

from ftc_common import local_delivery


class FakeSub:
    def __init__(self, topic, log, raw=False):
        self.topic, self.raw = topic, raw
        self.callback = lambda msg: log.append((topic, msg))


class FakePub:
    def __init__(self, topic, log):
        self.publish = lambda msg: log.append(('middleware ' + topic, msg))


class FakeNode:
    def __init__(self, log, outputs=(), inputs=(), stage=True):
        self.spec = SimpleNamespace(outputs=tuple(SimpleNamespace(topic=t) for t in outputs)) \
            if stage else None
        self._pubs = {t: FakePub(t, log) for t in (*outputs, '/diagnostics')}
        self.subscriptions = [FakeSub(t, log) for t in inputs]

    def destroy_subscription(self, sub):
        self.subscriptions.remove(sub)


def test_a_stage_output_read_in_the_process_is_handed_over_and_still_published():
    log = []
    tracker = FakeNode(log, outputs=('/ftc/path',), inputs=('/sensors/odom',))
    observer = FakeNode(log, outputs=('/ftc/state',), inputs=('/ftc/path', '/sensors/imu'))
    gate = FakeNode(log, inputs=('/ftc/state', '/diagnostics'), stage=False)
    assert local_delivery.link([tracker, observer, gate]) == {'/ftc/path': 1, '/ftc/state': 1}
    # the middleware subscriptions to in-process stage outputs are gone, the others stay
    # (/diagnostics is no stage output: it stays on the middleware)
    assert [s.topic for s in tracker.subscriptions] == ['/sensors/odom']
    assert [s.topic for s in observer.subscriptions] == ['/sensors/imu']
    assert [s.topic for s in gate.subscriptions] == ['/diagnostics']
    # a publish goes to the middleware first (recorder, other processes), then to the local
    # reader, the very object
    msg = object()
    tracker._pubs['/ftc/path'].publish(msg)
    assert log == [('middleware /ftc/path', msg), ('/ftc/path', msg)]
    log.clear()
    tracker._pubs['/diagnostics'].publish(msg)
    assert log == [('middleware /diagnostics', msg)]


def test_raw_subscriptions_and_outputs_read_elsewhere_are_left_alone():
    log = []
    stage = FakeNode(log, outputs=('/ftc/cmd',))
    recorder = FakeNode(log, inputs=('/ftc/cmd',), stage=False)
    recorder.subscriptions[0].raw = True      # a recorder takes the serialized bytes
    assert local_delivery.link([stage, recorder]) == {}
    assert [s.topic for s in recorder.subscriptions] == ['/ftc/cmd']


def test_it_can_be_turned_off(monkeypatch):
    monkeypatch.setenv(local_delivery.ENV, '0')
    assert not local_delivery.enabled()
    monkeypatch.delenv(local_delivery.ENV)
    assert local_delivery.enabled()


def test_deliveries_keep_the_publication_order_across_readers():
    """A reader that publishes while being delivered to (the observer computing the next
    period as soon as the SMC's command arrives) does not overtake the other readers of the
    first message: the allocator gets command k before anything published after it."""
    log = []
    smc = FakeNode(log, outputs=('/ftc/cmd',))
    observer = FakeNode(log, outputs=('/ftc/state',), inputs=('/ftc/cmd',))
    allocator = FakeNode(log, inputs=('/ftc/cmd', '/ftc/state'), stage=False)
    # the observer's reaction to command k: its state of period k+1
    observer.subscriptions[0].callback = lambda msg: (
        log.append(('observer', msg)), observer._pubs['/ftc/state'].publish(f'state {msg}'))
    allocator.subscriptions[0].callback = lambda msg: log.append(('allocator', msg))
    allocator.subscriptions[1].callback = lambda msg: log.append(('allocator', msg))
    local_delivery.link([smc, observer, allocator])
    smc._pubs['/ftc/cmd'].publish('cmd k')
    readers = [entry for entry in log if not entry[0].startswith('middleware')]
    assert readers == [('observer', 'cmd k'), ('allocator', 'cmd k'),
                       ('allocator', 'state cmd k')]
