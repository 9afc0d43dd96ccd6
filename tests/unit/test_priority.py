"""Real-time priority of a node's threads: every thread of a node's own process, threads it
starts later too; nothing in a process the node only shares."""

import json
import os
import subprocess
import sys

CHILD = """
import json, os, threading
from eha_msgs_py import priority
hosted = priority.process_priority()
priority.own_process()
before = threading.Thread(target=threading.Event().wait, daemon=True)
before.start()
granted = priority.process_priority()
after = threading.Thread(target=threading.Event().wait, daemon=True)
after.start()
policies = {t: [os.sched_getscheduler(int(t)), os.sched_getparam(int(t)).sched_priority]
            for t in os.listdir("/proc/self/task")}
print(json.dumps({"hosted": hosted, "granted": granted, "policies": policies}))
"""


def test_a_node_s_own_process_runs_every_thread_at_its_priority_a_hosted_one_none():
    out = json.loads(subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                                    check=True, timeout=60).stdout)
    assert out["hosted"] is None  # not its process: nothing asked, nothing changed
    if os.geteuid() == 0:
        assert out["granted"] is True
    if out["granted"]:
        from eha_msgs_py.priority import NODE_PRIORITY
        assert len(out["policies"]) == 3
        assert all(p == [os.SCHED_FIFO, NODE_PRIORITY] for p in out["policies"].values()), out
    else:
        assert all(p[0] == os.SCHED_OTHER for p in out["policies"].values()), out
