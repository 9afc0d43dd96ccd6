"""bag_recorder: the full contract at 1 kHz over the paper's scenario, nothing lost, a bag
with the metadata ros2 bag reads that an independent MCAP reader accepts, closed cleanly on
SIGTERM and Ctrl-C, in MCAP and sqlite3."""

import json
import resource
import signal
import time

import pytest
import yaml
from bag_helpers import check_metadata
from process_helpers import output, start, stop, wait_for_tick

from eha_sim.bags.io import BagError, read_messages
from eha_sim.bags.recovery import CutMcap, recover

DURATION = 5.0
TICKS = round(DURATION * 1000) + 1


def record_run(out, sig, rec_preexec=None) -> tuple[int, str]:
    """The paper's step and load over DURATION s, recorded; the recorder is stopped with `sig`
    once the run is over. Returns the recorder's exit code and output."""
    plant_log = out.parent / f"{out.name}_plant.log"
    rec = start("bag_recorder", f"output:={out}", "use_sim_time:=true", preexec=rec_preexec)
    nodes = [start("controller_node", "use_sim_time:=true", "setpoint.kind:=step",
                   "setpoint.value:=0.01"),
             start("load_node", "use_sim_time:=true"),
             # tick 0 waits for the controller and the recorder
             start("plant_node", f"stop_time:={DURATION}", "start_subscribers:=2", log=plant_log)]
    try:
        deadline = time.monotonic() + 120
        while "stop_time" not in plant_log.read_text() and time.monotonic() < deadline:
            assert nodes[-1].poll() is None, plant_log.read_text()
            time.sleep(0.2)
        time.sleep(1.5)  # the last tick's messages and a status after them reach the recorder
    finally:
        rec_code = stop(rec, sig=sig)[0]
        stop(*nodes)
    if sig != signal.SIGKILL:
        assert rec_code == 0, output(rec)
    return rec_code, output(rec, tail=100_000)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec") / "run"
    record_run(out, signal.SIGTERM)  # the way a supervisor stops it
    return out


def test_nothing_lost_at_1khz(recording):
    meta = yaml.safe_load((recording / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    # every tick once (a tick nobody answered in time is sent again, and recorded again)
    for topic in ("/eha/joint_states", "/eha/chamber1_pressure", "/eha/chamber2_pressure",
                  "/eha/accumulator_pressure", "/eha/voltage_command"):
        stamps = {t for _, t, _ in read_messages(recording, [topic])}
        assert stamps == {k * 1_000_000 for k in range(TICKS)}, topic
        assert TICKS <= counts[topic] <= TICKS + 5, (topic, counts[topic])
    assert TICKS <= counts["/eha/motor_current"] <= TICKS + 5
    clock = {t for _, t, _ in read_messages(recording, ["/clock"])}
    every_10th = {k * 10_000_000 for k in range(TICKS // 10 + 1)}
    assert every_10th <= clock and len(clock - every_10th) <= 5  # + a tick sent again
    assert TICKS // 10 + 1 <= counts["/clock"] <= TICKS // 10 + 6  # + ticks sent again
    assert counts["/eha/external_force"] >= DURATION / 0.05  # announced every /clock
    check_metadata(recording, "mcap")  # what ros2 bag info reads
    # recorded versus published, by the publishers' own counts (their last status in the bag)
    published = {"load": 0, "controller": 0}  # the highest counts reported (stamps can tie)
    for _, _, msg in read_messages(recording, ["/diagnostics"]):
        for st in msg.status:
            v = {kv.key: kv.value for kv in st.values}
            if st.name == "eha_load: status":
                published["load"] = max(published["load"], int(v["published_count"]))
            elif st.name == "eha_controller: status":  # an answer per state, again per repeat
                n = int(v["states_count"]) + int(v["repeated_count"])
                published["controller"] = max(published["controller"], n)
    # a tick the plant sent again is answered again with the same bytes, which the recorder
    # counts as a repeat and does not record (how many: timing, a loaded machine's)
    skipped = json.loads(meta["custom_data"]["eha.repeats_skipped"])
    # and what a publisher sent before the recorder matched it, which the recorder says: a
    # load node that saw no /clock publisher within its WALL_AFTER_S (a plant slow to start
    # on a loaded machine) sends on the wall clock until it does, perhaps before the recorder
    # matched it (once here: eha.joined_after {"/eha/external_force": 1}); a tick topic never
    # (tick 0 waits for the recorder)
    joined = json.loads(meta["custom_data"]["eha.joined_after"])
    assert set(joined) <= {"/eha/external_force"}, joined
    assert published["load"] == (counts["/eha/external_force"] + skipped.get("/eha/external_force", 0)
                                 + joined.get("/eha/external_force", 0)), (skipped, joined)
    assert published["controller"] == (counts["/eha/voltage_command"]
                                       + skipped.get("/eha/voltage_command", 0)), skipped


def test_timestamps_are_the_simulated_ticks(recording):
    stamps = [t for _, t, _ in read_messages(recording, ["/eha/joint_states"])]
    assert sorted(set(stamps)) == [k * 1_000_000 for k in range(TICKS)]
    assert stamps == sorted(stamps)  # in time order
    x = {t: m.position[0] for _, t, m in read_messages(recording, ["/eha/joint_states"])}
    assert abs(x[2_400_000_000] - 0.01) < 2e-4
    assert min(v for t, v in x.items() if t >= 2_500_000_000) < 0.0095
    # The unstamped current is filed under its time of arrival on the recorder's simulated
    # clock (the last /clock, every 10th tick), as ros2 bag records: simulated time, near its tick
    current = sorted(t for _, t, _ in read_messages(recording, ["/eha/motor_current"]))
    ticks = sorted(stamps)
    assert len(current) == len(ticks)
    off = [a - b for a, b in zip(ticks, current, strict=True)]
    assert max(map(abs, off)) <= 50_000_000, (min(off), max(off))
    assert sum(t % 10_000_000 == 0 for t in current) >= 0.95 * len(current)  # on the /clock grid


def test_an_independent_mcap_reader_reads_it(recording):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(next(recording.glob("*.mcap")), "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        types = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        assert types["/eha/joint_states"] == "sensor_msgs/msg/JointState"
        assert types["/eha/external_force"] == "geometry_msgs/msg/WrenchStamped"
        n, last = 0, None
        for _, _channel, message, decoded in reader.iter_decoded_messages(topics=["/eha/joint_states"]):
            n += 1
            last = decoded
            assert message.log_time == decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec
    assert TICKS <= n <= TICKS + 5
    assert list(last.name) == ["piston", "motor"] and abs(last.position[0] - 0.01) < 2e-4


@pytest.mark.parametrize("sig, storage", [(signal.SIGTERM, "mcap"), (signal.SIGINT, "mcap"),
                                          (signal.SIGTERM, "sqlite3")],
                         ids=["SIGTERM", "Ctrl-C", "SIGTERM-sqlite3"])
def test_a_stop_mid_run_leaves_a_readable_bag(tmp_path, sig, storage):
    out = tmp_path / "cut"
    rec = start("bag_recorder", f"output:={out}", "use_sim_time:=true", f"storage:={storage}",
                "topics:=['/eha/joint_states']")
    nodes = [start("controller_node", "use_sim_time:=true"),
             start("plant_node", "wait_for_load:=false", "start_subscribers:=2",
                   "real_time_factor:=1.0")]
    try:
        wait_for_tick(1000, [rec, *nodes])  # the recorder in the handshake holds tick 950 or more
        assert stop(rec, sig=sig) == [0], output(rec)
    finally:
        stop(rec, *nodes)
    check_metadata(out, storage)
    stamps = sorted(t for _, t, _ in read_messages(out))  # a tick sent again is filtered out
    assert len(stamps) > 500
    assert stamps == [k * 1_000_000 for k in range(len(stamps))]  # a gap-free prefix


def test_a_sigkilled_recorder_loses_at_most_the_last_chunk(tmp_path):
    out = tmp_path / "killed"
    assert record_run(out, signal.SIGKILL)[0] == -signal.SIGKILL
    assert not (out / "metadata.yaml").exists()  # the recorder had no chance to finish it
    with pytest.raises(BagError, match="eha recover"):  # the reader says what to do
        next(read_messages(out))
    cut = CutMcap(out)
    messages = list(cut.messages())
    assert cut.torn < 2**20  # at most a torn last chunk on disk
    dest, counts, _ = recover(out)
    stamps = sorted({t for _, t, _ in read_messages(dest, ["/eha/joint_states"])})
    assert stamps == [k * 1_000_000 for k in range(len(stamps))]  # a gap-free prefix
    assert sum(counts.values()) == len(messages)
    # every tick reached the recorder; only those in the chunk it was filling (< 1 MiB) are lost
    per_tick = sum(len(d) + 31 for *_, d in messages) / len(stamps)  # record bytes per tick
    assert TICKS - len(stamps) <= 2**20 / per_tick + 1
    assert len(stamps) > TICKS // 2


FILE_LIMIT = 3 * 2**19  # bytes: 1.5 MiB, room for one chunk of the recording and part of a second


def limit_file_size() -> None:
    """In the recorder's process: files cannot grow past FILE_LIMIT (a full disk, to it)."""
    resource.setrlimit(resource.RLIMIT_FSIZE, (FILE_LIMIT, FILE_LIMIT))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails instead of the process


def test_a_full_disk_stops_the_recording_and_keeps_its_chunks(tmp_path):
    out = tmp_path / "full"
    _, text = record_run(out, signal.SIGTERM, rec_preexec=limit_file_size)  # exit 0 asserted
    assert text.count("recording stopped") == 1 and "eha recover" in text  # said once
    assert next(out.glob("*.mcap")).stat().st_size <= FILE_LIMIT
    assert not (out / "metadata.yaml").exists()  # the file was left as it was
    dest, counts, _ = recover(out)
    stamps = sorted({t for _, t, _ in read_messages(dest, ["/eha/joint_states"])})
    assert stamps == [k * 1_000_000 for k in range(len(stamps))]  # the ticks up to the failure
    assert 500 < len(stamps) < TICKS
