#!/usr/bin/env python3
"""Start a retrieval and follow it to the end, then print the final state, graph and map.

    python3 follow_retrieval.py --connect tcp/127.0.0.1:7447 --cell cell0 --time-limit 120

Exit status: 0 if the target was retrieved, 1 if the task failed, 2 on errors.
"""

import argparse
import json
import sys

import rummage_client as rc


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--connect", default=rc.DEFAULT_ENDPOINT)
    p.add_argument("--cell", default=rc.DEFAULT_CELL)
    p.add_argument("--target", default="target", help="model name (or id, if numeric)")
    p.add_argument("--algorithm", choices=rc.ALGORITHMS, default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--time-limit", type=float, default=None, help="task time limit (s)")
    p.add_argument("--timeout", type=float, default=600.0, help="how long to follow the task (s)")
    p.add_argument("--dot", help="write the final dependency graph (DOT) to this file")
    a = p.parse_args()
    target = int(a.target) if a.target.isdigit() else a.target

    try:
        with rc.connect(a.connect, cell=a.cell) as client:
            print(f"planner: {client.planner_state().phase}; workers: {', '.join(client.workers()) or 'none'}")
            # Subscribe before starting, so that no event is missed.
            with client.events() as events:
                task = client.start_retrieval(target, a.algorithm, a.seed, a.time_limit)
                print(f"started {task}")
                for ev in events.follow(task, timeout=a.timeout):
                    print(f"[{ev.seq:4d}] {ev.phase:<18} it {ev.iteration:<3} {ev.message}")
            st = client.wait_done(timeout=30.0, task_id=task)
            print(f"\nphase {st.phase} after {st.iteration} iterations, {len(st.actions)} actions, "
                  f"{st.timings.wall_s:.1f} s wall ({st.timings.planning_s:.1f} s planning)")
            if st.failure:
                print(f"failure: {st.failure}")
            for act in st.actions:
                print(f"  #{act.index} {act.kind} o{act.object}: {act.outcome} {act.outcome_reason or ''}")
            g = client.graph()
            print(f"graph: {len(g.get('nodes', []))} nodes, {len(g.get('edges', []))} edges")
            if a.dot:
                with open(a.dot, "w") as f:
                    f.write(client.graph("dot"))
            try:
                m = client.map_summary()
                print("map:", json.dumps({k: m[k] for k in ("version", "free", "occupied", "occluded", "unknown")}))
            except rc.RemoteError as e:
                print(f"map: {e.message}")
            return 0 if st.phase == "succeeded" else 1
    except rc.RetrievalRefused as e:
        print(f"refused: {e.reason}", file=sys.stderr)
        return 2
    except rc.RummageError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
