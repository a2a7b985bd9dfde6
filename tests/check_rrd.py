#!/usr/bin/env python3
"""Check an spt-vcc rerun recording with the stock rerun tools (rerun-sdk==0.36.3).

Usage: check_rrd.py FILE.rrd EXPECT

EXPECT is a JSON object (inline, or a path to a .json file) with any of:
  entity_paths:    list of entity paths that must hold data
  particle_frames: exact number of sim_time points of world/sand/particles positions
  min_particle_frames: a lower bound instead (for cut recordings)
  e_blow_last:     the last plots/energy/E_blow value (on sim_time) ...
  rel_tol:         ... to this relative tolerance (default 1e-9)
  blueprint:       true if a blueprint store must be present

Exit 0 and print "ok: ..." when every expectation holds; else print what failed, exit 1.
"""

import json
import os
import subprocess
import sys

import pyarrow as pa

PARTICLES = "world/sand/particles"
E_BLOW = "plots/energy/E_blow"
VERIFIED = "1 file verified without error."


def fail(msg):
    print(f"FAIL: {msg}")
    sys.exit(1)


def verify(path):
    """`rerun rrd verify` must say so in words: a garbage file also exits 0."""
    p = subprocess.run(["rerun", "rrd", "verify", path], capture_output=True, text=True)
    out = p.stdout + p.stderr
    if p.returncode != 0 or VERIFIED not in out:
        fail(f"rerun rrd verify (exit {p.returncode}):\n{out.strip()}")


def stats(path):
    p = subprocess.run(["rerun", "rrd", "stats", path], capture_output=True, text=True)
    if p.returncode != 0:
        fail(f"rerun rrd stats (exit {p.returncode}):\n{(p.stdout + p.stderr).strip()}")
    return p.stdout


def column(batch, pred):
    """The first column whose name satisfies pred, or None."""
    for i, name in enumerate(batch.schema.names):
        if pred(name):
            return batch.column(i)
    return None


def durations_secs(col):
    """sim_time values as float seconds (a duration column, or int64 nanoseconds)."""
    if pa.types.is_duration(col.type):
        col = col.cast(pa.duration("ns")).cast(pa.int64())
    return [None if v is None else v / 1e9 for v in col.to_pylist()]


def read(path):
    import rerun.experimental as rre

    reader = rre.RrdReader(path)
    blueprints = len(reader.blueprints())
    entities = set()
    particle_times = set()
    e_blow = []  # (sim_time, value)
    for chunk in reader.stream().to_chunks():
        if chunk.is_empty:
            continue
        ent = chunk.entity_path.lstrip("/")
        entities.add(ent)
        if ent not in (PARTICLES, E_BLOW) or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        t = column(batch, lambda n: n == "sim_time")
        if t is None:
            continue
        times = durations_secs(t)
        if ent == PARTICLES:
            pos = column(batch, lambda n: n.endswith("positions"))
            if pos is None:
                continue
            for ti, p in zip(times, pos.to_pylist()):
                if ti is not None and p is not None:
                    particle_times.add(ti)
        else:
            sc = column(batch, lambda n: n.endswith("scalars"))
            if sc is None:
                continue
            for ti, v in zip(times, sc.to_pylist()):
                if ti is not None and v:
                    e_blow.append((ti, v[-1]))
    return blueprints, entities, particle_times, e_blow


def main():
    if len(sys.argv) != 3:
        print(__doc__)
        sys.exit(2)
    path, expect = sys.argv[1], sys.argv[2]
    if os.path.isfile(expect):
        with open(expect) as f:
            expect = f.read()
    exp = json.loads(expect)

    verify(path)
    st = stats(path)
    blueprints, entities, particle_times, e_blow = read(path)

    missing = [p for p in exp.get("entity_paths", []) if p.lstrip("/") not in entities]
    if missing:
        fail(f"missing entity paths {missing}; found {sorted(entities)}")
    if exp.get("blueprint") and blueprints == 0:
        fail("no blueprint store")
    n = len(particle_times)
    if "particle_frames" in exp and n != exp["particle_frames"]:
        fail(f"{n} particle frames on sim_time, expected {exp['particle_frames']}")
    if "min_particle_frames" in exp and n < exp["min_particle_frames"]:
        fail(f"{n} particle frames on sim_time, expected at least {exp['min_particle_frames']}")
    last = None
    if "e_blow_last" in exp:
        if not e_blow:
            fail(f"no {E_BLOW} values")
        last = max(e_blow, key=lambda tv: tv[0])[1]
        want = exp["e_blow_last"]
        tol = exp.get("rel_tol", 1e-9)
        if abs(last - want) > tol * max(abs(want), 1e-300):
            fail(f"last E_blow {last!r}, expected {want!r} (rel tol {tol})")

    size = os.path.getsize(path)
    print(
        f"ok: {path}: {size} bytes, {len(entities)} entities, {n} particle frames, "
        f"last E_blow {last!r}, {blueprints} blueprint(s); rrd stats: {len(st.splitlines())} lines"
    )


if __name__ == "__main__":
    main()
