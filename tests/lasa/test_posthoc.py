"""The post-sweep measurements' cache: a measurement is read back instead of measured again, and
runs in worker processes when there are several."""

from __future__ import annotations

from geods_cli import runs


def test_measure_all_reads_back_and_counts_workers(tmp_path, monkeypatch):
    from geods_cli.lasa import posthoc

    calls = []

    def measure(x, folder):
        calls.append(x)
        folder.mkdir(parents=True, exist_ok=True)
        runs.write_metrics(folder, {"x": x})
        return {"x": x}

    tasks = [(tmp_path / "a", (1,)), (tmp_path / "b", (2,))]
    assert posthoc.measure_all(tasks, measure, n_jobs=1) == [{"x": 1}, {"x": 2}]
    assert posthoc.measure_all(tasks, measure, n_jobs=1) == [{"x": 1}, {"x": 2}] and calls == [1, 2]  # read back
    (tmp_path / "b" / runs.METRICS).write_text("{not json")  # an unreadable record is measured again
    monkeypatch.setattr(posthoc.os, "cpu_count", lambda: 1)  # -1 = one per core (here: one, in-process)
    assert posthoc.measure_all(tasks, measure, n_jobs=-1)[1] == {"x": 2} and calls == [1, 2, 2]


def test_a_folder_measured_by_another_process_is_waited_for_and_read_back(tmp_path):
    """Two sweeps on one cache: the second waits on the folder's lock and reads the first's record."""
    import subprocess
    import sys
    from geods_cli.lasa import posthoc

    folder = tmp_path / "m"
    folder.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time, json, pathlib\n"
        "from geods_cli.tables.lock import Lock\n"
        "f = pathlib.Path(sys.argv[1]); lock = Lock(f / 'lock'); assert lock.acquire()\n"
        "print('held', flush=True); time.sleep(1.5)\n"
        "(f / 'metrics.json').write_text(json.dumps({'x': 'theirs'}))\n"), str(folder)],
        stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    calls = []
    out = posthoc.measure_all([(folder, (1,))], lambda x, f: calls.append(x) or {"x": "mine"}, n_jobs=1)
    holder.wait(timeout=30)
    assert out == [{"x": "theirs"}] and calls == []  # it waited: measuring itself would give 'mine'
