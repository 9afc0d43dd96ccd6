"""Cut-off and corrupt bags: the readers, the player and the report say what is wrong (no
traceback), and `eha recover` makes a bag of every complete chunk of a cut-off recording."""

import shutil
import subprocess
import sys

import pytest
from bag_helpers import clock_bag
from process_helpers import output, start

from eha_sim.bags.io import BagError, read_messages
from eha_sim.bags.recovery import CutMcap, recover
from eha_sim.bags.reference import bags_dir

N = 60_000  # /clock messages of 16 bytes: 3 chunks of 1 MiB and a part


@pytest.fixture
def cut(tmp_path):
    """A bag cut as a killed recorder leaves it: no metadata.yaml, the MCAP file ends inside
    a chunk. Returns the bag and the message count of its complete chunks (read from the
    intact file's summary with the independent `mcap` reader)."""
    from mcap.reader import make_reader

    bag = clock_bag(tmp_path / "cut", N)
    mcap = next(bag.glob("*.mcap"))
    with open(mcap, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    assert len(chunks) >= 3
    third = chunks[2]
    cut_at = third.chunk_start_offset + third.chunk_length // 2  # inside the third chunk
    complete = chunks[1].message_end_time // 10**6 + 1  # messages in time order, one per ms
    (bag / "metadata.yaml").unlink()
    with open(mcap, "r+b") as fh:
        fh.truncate(cut_at)
    return bag, complete


def test_a_cut_bag_is_refused_with_what_to_do(cut):
    bag, _ = cut
    with pytest.raises(BagError, match=f"no metadata.yaml.*eha recover {bag}"):
        list(read_messages(bag))


def test_recover_keeps_every_complete_chunk(cut):
    bag, complete = cut
    dest, counts, torn = recover(bag)
    assert 0 < torn < 2**20 + 64  # the torn half of the third chunk, no more
    stamps = [t for _, t, _ in read_messages(dest)]
    assert counts == {"/clock": complete} and len(stamps) == complete
    assert stamps == [k * 10**6 for k in range(complete)]  # the first messages, in order
    assert (bag / "cut.mcap").stat().st_size > 0 and not (bag / "metadata.yaml").exists()  # untouched
    assert dest == bag.with_name("cut_recovered")
    assert recover(bag / "cut.mcap", bag.with_name("again"))[1] == counts  # the file given


def test_an_intact_bag_has_nothing_torn(tmp_path):
    cut = CutMcap(clock_bag(tmp_path / "whole", 10))
    assert len(list(cut.messages())) == 10 and cut.torn == 0


def test_recover_refuses_what_is_not_an_mcap_recording(tmp_path):
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk.mcap").write_bytes(b"not a bag at all")
    with pytest.raises(BagError, match="not an MCAP file"):
        recover(tmp_path / "junk")
    with pytest.raises(BagError, match="expected one .mcap file"):
        recover(tmp_path)


def eha(*args):
    return subprocess.run([sys.executable, "-m", "eha_sim.tools.cli", *args], capture_output=True,
                          text=True, timeout=120)


def test_the_player_gives_a_clear_error_on_a_cut_bag(cut):
    bag, _ = cut
    p = start("bag_player", f"bag:={bag}")
    assert p.wait(timeout=30) == 2
    text = output(p)
    assert "cannot start" in text and "eha recover" in text and "Traceback" not in text


def test_the_report_gives_a_clear_error_on_a_corrupt_bag(tmp_path):
    bags = tmp_path / "bags"
    shutil.copytree(bags_dir(), bags)
    mcap = next((bags / "step_load").glob("*.mcap"))
    with open(mcap, "r+b") as fh:  # the file ends early, metadata.yaml still claims it all
        fh.truncate(mcap.stat().st_size // 2)
    r = eha("report", "--bags", str(bags), "--out", str(tmp_path / "fig"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "step_load" in r.stderr and "not a readable rosbag2 bag" in r.stderr
    assert "eha recover" in r.stderr  # metadata.yaml is there, the file is cut: what to do


def test_a_cut_bag_given_as_its_mcap_file_names_recover(cut):
    bag, complete = cut
    mcap = next(bag.glob("*.mcap"))
    p = start("bag_player", f"bag:={mcap}")
    assert p.wait(timeout=30) == 2
    text = output(p)
    assert "cannot start" in text and f"eha recover {mcap}" in text and "Traceback" not in text
    r = eha("recover", str(mcap))  # and recover takes the file as it is named
    assert r.returncode == 0 and f"{complete} messages" in r.stdout, r.stderr


def test_the_recover_command(cut):
    bag, complete = cut
    r = eha("recover", str(bag))
    assert r.returncode == 0, r.stderr
    assert f"{complete} messages" in r.stdout
    r = eha("recover", str(bag))  # the recovered bag exists: never overwritten
    assert r.returncode == 2 and "exists already" in r.stderr


def test_the_independent_reader_streams_a_cut_bag_as_far_as_recover(cut):
    """The `mcap` package reads the cut file itself as a stream: the same complete chunks."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    bag, complete = cut
    n = 0
    with open(bag / "cut.mcap", "rb") as fh:
        with pytest.raises(EndOfFile):  # where the file was cut
            for record in StreamReader(fh).records:
                n += isinstance(record, Message)
    assert n == complete
