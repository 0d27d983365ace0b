"""Any run directory can be re-scored and replayed (issue 10 item 5).

A run of a scenario file that is then deleted, its run directory moved elsewhere: ``metrics``,
``plot`` and ``reprocess`` read the scenario the bag carries (``/run/scenario``, and the copy
``DIR/scenario.yaml``) and give the metrics of the end of the run; without metrics.json (a
failed run) too. A killed recorder's bag (no metadata.yaml, no MCAP summary) is re-indexed
with one line on what was lost; a SIGKILL of the writer loses at most a simulated second.
"""
from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

#: keys of metrics.json that depend on the wall clock of the run, or say how it ended (not in the bag)
WALL = {"wall_time_s", "real_time_factor", "status", "interrupted", "reason"}


def cli(*args: str, timeout: float = 180.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ftc_tools.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


def _summary(stdout: str) -> list[str]:
    """The printed summary without the wall-clock lines."""
    return [ln for ln in stdout.splitlines() if not ln.startswith(("wall time", "real-time factor"))]


def _same(a: dict, b: dict) -> None:
    assert a.keys() - WALL == b.keys() - WALL
    for key in a.keys() - WALL:
        x, y = a[key], b[key]
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x):
            assert math.isnan(y), key
        else:
            assert x == y, key


@pytest.fixture(scope="module")
def moved(tmp_path_factory):
    """A 2 s run of a copy of steady_state_circle, its YAML deleted and its directory moved."""
    from vehicle_sim.scenario import resolve_scenario_file

    root = tmp_path_factory.mktemp("rescore")
    text = resolve_scenario_file("steady_state_circle").read_text()
    text = re.sub(r"(?m)^duration_s:.*$", "duration_s: 2.0", text)
    yaml_file = root / "elsewhere" / "my_circle.yaml"
    yaml_file.parent.mkdir()
    yaml_file.write_text(text)
    result = cli("run", str(yaml_file), "--config", "passive_ftc", "--out", str(root / "run"), "--in-process")
    assert result.returncode == 0, result.stderr[-2000:]
    shutil.rmtree(yaml_file.parent)
    dst = root / "moved" / "run"
    dst.parent.mkdir()
    shutil.move(root / "run", dst)
    return dst, text, str(yaml_file)


def test_the_scenario_travels_with_the_run(moved):
    from ftc_tools.bag_io import SCENARIO_FILE_KEY, bag_scenario, custom_data

    run, text, source = moved
    assert (run / "scenario.yaml").read_text() == text      # the file's text, exactly
    assert bag_scenario(run / "bag") == text
    assert custom_data(run / "bag")[SCENARIO_FILE_KEY] == source


def test_metrics_of_a_moved_run_of_a_deleted_scenario_file(moved):
    from ftc_tools.metrics import format_summary
    from ftc_tools.run_metrics import metrics_from_bag, run_configuration, run_scenario

    run, _, source = moved
    old = json.loads((run / "metrics.json").read_text())
    assert old["scenario_file"] == source and not Path(source).exists()
    result = cli("metrics", str(run))
    assert result.returncode == 0, result.stderr
    assert _summary(result.stdout) == _summary(format_summary(old))
    scenario, where = run_scenario(run, run / "bag", {})
    assert "recorded in" in where and str(scenario.source) == source
    _same(metrics_from_bag(run / "bag", scenario, run_configuration(run, {}), None), old)


def test_a_failed_run_without_metrics_json_nor_scenario_copy(moved, tmp_path):
    """The bag alone: scenario from /run/scenario, configuration from params/."""
    from ftc_tools.metrics import format_summary

    run = tmp_path / "failed"
    shutil.copytree(moved[0], run)
    old = json.loads((run / "metrics.json").read_text())
    (run / "metrics.json").unlink()
    (run / "scenario.yaml").unlink()
    result = cli("metrics", str(run))
    assert result.returncode == 0, result.stderr
    expected = {k: v for k, v in old.items() if k not in WALL}
    assert _summary(result.stdout) == _summary(format_summary(expected))
    assert "configuration                     passive_ftc" in result.stdout


def test_plot_and_reprocess_of_the_moved_run(moved, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(moved[0], run)
    (run / "metrics.json").unlink()
    result = cli("plot", str(run))
    assert result.returncode == 0, result.stderr
    assert (run / "plots" / "summary.png").is_file()
    result = cli("reprocess", str(run), "--stage", "observer")
    assert result.returncode == 0, result.stderr
    assert "identical" in result.stdout


def test_an_old_bag_falls_back_to_the_scenario_metrics_json_names(moved, tmp_path):
    """A bag without /run/scenario and no scenario.yaml (recorded before): the file metrics.json
    names (gone here), then the shipped scenario of its name, as before; nothing: one sentence."""
    from test_bad_bags import _rewrite_bag

    from ftc_tools.bag_io import SCENARIO_TOPIC, bag_counts
    from ftc_tools.metrics import format_summary

    run = tmp_path / "old"
    shutil.copytree(moved[0], run, ignore=shutil.ignore_patterns("bag", "scenario.yaml"))
    _rewrite_bag(moved[0] / "bag", run / "bag", drop={SCENARIO_TOPIC})
    assert SCENARIO_TOPIC not in bag_counts(run / "bag")
    old = json.loads((run / "metrics.json").read_text())
    result = cli("metrics", str(run))
    assert result.returncode == 0, result.stderr
    shipped = [ln for ln in _summary(result.stdout) if not ln.startswith("scenario file")]
    assert shipped == [ln for ln in _summary(format_summary(old)) if not ln.startswith("scenario file")]
    assert "scenarios/steady_state_circle.yaml" in result.stdout
    (run / "metrics.json").write_text("{}")
    result = cli("metrics", str(run))
    assert result.returncode == 2 and "cannot tell the bag's scenario" in result.stderr


def _mcap_layout(path: Path):
    from mcap.reader import make_reader
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    return sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)


@pytest.mark.parametrize("cut", ["summary", "mid_chunk"])
def test_a_killed_recorders_bag_is_reindexed_and_scored(moved, tmp_path, cut):
    from ftc_tools.bag_io import bag_counts

    run = tmp_path / "killed"
    shutil.copytree(moved[0], run)
    full_counts = bag_counts(run / "bag")
    old = json.loads((run / "metrics.json").read_text())
    (run / "bag" / "metadata.yaml").unlink()
    (run / "metrics.json").unlink()
    mcap = run / "bag" / "bag.mcap"
    chunks = _mcap_layout(mcap)
    assert len(chunks) >= 3          # a chunk per simulated second, and the last one at close
    last = chunks[-1]
    end = (last.chunk_start_offset + last.chunk_length + last.message_index_length if cut == "summary"
           else chunks[-2].chunk_start_offset + chunks[-2].chunk_length // 2)
    data = mcap.read_bytes()
    mcap.write_bytes(data[:end])
    result = cli("metrics", str(run))
    assert result.returncode == 0, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "had no metadata.yaml" in lines[0] and "re-indexed" in lines[0], lines
    if cut == "summary":
        assert "without the MCAP summary" in lines[0]
        assert "duration                          2.00 s" in result.stdout
        assert bag_counts(run / "bag") == full_counts            # nothing lost but the index
    else:
        assert re.search(r"the last [\d,]+ bytes \(a chunk of t = [\d.]+ to [\d.]+ s, cut off", lines[0])
        counts = bag_counts(run / "bag")
        assert sum(counts.values()) < sum(full_counts.values())
        duration = float(re.search(r"duration\s+([\d.]+) s", result.stdout).group(1))
        assert 0.9 <= duration < old["duration_s"]
    # the re-indexed bag: metadata.yaml now, the same line again, and replay plays it
    assert (run / "bag" / "metadata.yaml").is_file()
    again = cli("metrics", str(run))
    assert again.returncode == 0 and again.stderr.strip() == lines[0], again.stderr
    replay = cli("replay", str(run / "bag"), "--rate", "50")
    assert replay.returncode == 0, replay.stderr
    published = int(re.search(r"replay: (\d+) messages published", replay.stderr).group(1))
    assert published == sum(bag_counts(run / "bag").values())


WRITER = textwrap.dedent("""
    import sys
    from ftc_tools.bag_io import BagWriter
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    flush = None if sys.argv[2] == "none" else int(sys.argv[2])
    w = BagWriter(sys.argv[1], store, flush_every_ns=flush)
    topics = [f"/t{i}" for i in range(18)]
    for t in topics:
        w.add_topic(t, "std_msgs/msg/String")
    raw = store.serialize_cdr(store.types["std_msgs/msg/String"](data="x" * 150), "std_msgs/msg/String")
    n = 0
    for step in range(100 * 600):                     # 100 Hz of simulated time
        for t in topics:
            w.write(t, step * 10_000_000, raw)
            n += 1
            print(n, step * 10_000_000, flush=True)  # after the write returned
""")


def _kill_after(tmp_path: Path, flush: str, after_s: float) -> tuple[int, int, object]:
    """Run WRITER, SIGKILL it once it has written ``after_s`` simulated seconds; (messages it
    had written, last time written [ns], scan of what is readable)."""
    from ftc_tools.bag_salvage import scan_mcap

    bag = tmp_path / f"bag-{flush}"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(bag), flush], stdout=subprocess.PIPE,
                            text=True)
    last = (0, 0)
    for line in proc.stdout:
        last = tuple(int(x) for x in line.split())
        if last[1] >= after_s * 1e9:
            break
    proc.kill()
    rest, _ = proc.communicate(timeout=30)
    for line in rest.splitlines():          # written before the kill, still in the pipe
        if len(line.split()) == 2:
            last = tuple(int(x) for x in line.split())
    assert proc.returncode == -9
    return last[0], last[1], scan_mcap(next(bag.glob("*.mcap")))


def test_a_sigkill_loses_at_most_a_simulated_second(tmp_path):
    written, t_last, scan = _kill_after(tmp_path, str(10**9), 5.5)
    readable_end = max(c.end_ns for c in scan.chunks)
    lost = written - scan.readable
    print(f"SIGKILL at t = {t_last * 1e-9:.2f} s: {written} written, {scan.readable} readable, "
          f"{lost} lost ({(t_last - readable_end) * 1e-9:.2f} s)")
    assert scan.readable > 0 and lost >= 0
    assert t_last - readable_end <= 1e9 + 10_000_000       # one simulated second and a step
    assert lost <= 18 * 101
    # without the per-second chunk (rosbags' 1 MiB chunks alone) a kill loses far more
    written0, t0, scan0 = _kill_after(tmp_path, "none", 5.5)
    print(f"without: {written0} written, {scan0.readable} readable, {written0 - scan0.readable} lost")
    assert written0 - scan0.readable > lost


def test_garbage_over_a_chunk_boundary_loses_only_the_chunks_it_touches(moved, tmp_path):
    """The walk stops at the garbage; the chunks after it are found through the summary."""
    from mcap.reader import make_reader

    from ftc_tools.bag_salvage import scan_mcap

    src = moved[0] / "bag" / "bag.mcap"
    with src.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        total = sum(summary.statistics.channel_message_counts.values())
    hit = chunks[1]
    data = bytearray(src.read_bytes())
    start = hit.chunk_start_offset - 1000              # the message indexes before it, and its header
    data[start:start + 65536] = b"\xff" * 65536
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    scan = scan_mcap(bad)
    assert [c.offset for c in scan.chunks] == [c.chunk_start_offset for c in chunks if c is not hit]
    assert [b[0] for b in scan.bad_chunks] == [hit.chunk_start_offset]
    in_hit = {c.offset: sum(c.counts.values()) for c in scan_mcap(src).chunks}[hit.chunk_start_offset]
    assert scan.readable == total - in_hit > 0
    sentence = scan.damage(total)
    assert re.search(rf"is corrupt \(1 of {len(chunks)} chunks unreadable.*: {scan.readable} of {total} "
                     r"messages are readable, those of t = [\d.]+ to [\d.]+ s are lost", sentence), sentence
