#!/usr/bin/env python3
"""owl_data_bench: `owl data fsl` and `owl data events` as a user runs them.

Each measurement is a fresh process (the owl program of this build, default glibc allocator:
MALLOC_*/GLIBC_TUNABLES/LD_PRELOAD are removed from its environment) on generated inputs:
  fsl:    `owl data synth -n N` JSONL (N = 1 M, 10 M events), `owl data fsl IN -o OUT -j J`; and the
          bound: `dd` writing the bytes of the two output arrays into the same folder (fresh process)
  events: bench/data/data_make_recordings OUT N (OWAMcap files of 100 k events, zstd, 1 MiB
          chunks; screen messages point to videos that do not exist, hence --no-check-media),
          `owl data events DIR -o OUT --no-check-media -j J`
Runs are interleaved (round 1: every configuration, round 2: every configuration, ...) and the
best of --runs is reported: wall time, events/s (input events / wall), CPU (user+sys) and peak
resident memory (ru_maxrss from wait4), user and system time and minor page faults (ru_minflt). With --baseline OWL, the same runs are made with that
program too and the ratio is printed (e.g. the owl of the previous commit). Outputs of every
configuration are compared byte for byte with the first one's (1 M inputs; --no-compare skips).
Then `owl --help` against `owl-full --help` (--startup rounds): the start-up cost of loading libtorch.
--decode DIR also runs build/bench/media/decode_bench --dir DIR and --loader DIR the FSL frame
loader bench (--videos DIR), each as a fresh process with the same clean environment; --sizes ''
skips the owl runs.

  python3 bench/data/owl_data_bench.py                        # 1 M and 10 M, -j 1 and -j 2, best of 3
  python3 bench/data/owl_data_bench.py --sizes 1000000 --runs 5 --baseline /path/to/old/owl
  python3 bench/data/owl_data_bench.py --only fsl --jobs 1,2 --work /tmp/bench
"""
import argparse
import filecmp
import os
import shutil
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def clean_env():
    env = {k: v for k, v in os.environ.items()
           if not (k.startswith("MALLOC_") or k in ("GLIBC_TUNABLES", "LD_PRELOAD"))}
    return env


def run(cmd, quiet=True, extra_env=None):
    """Runs cmd as a fresh process; returns (wall s, user+sys s, peak RSS MiB, rc, output, (user s, sys s, minor page
    faults))."""
    t0 = time.monotonic()
    env = clean_env()
    env.update(extra_env or {})
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
    out = p.stdout.read()
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.monotonic() - t0
    p.stdout.close()
    p.returncode = os.waitstatus_to_exitcode(status)
    return (wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024.0, p.returncode, out.decode(errors="replace"),
            (ru.ru_utime, ru.ru_stime, ru.ru_minflt))


def loadavg():
    return "%.1f %.1f %.1f" % os.getloadavg()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--owl", help="owl program (default BUILD/apps/owl/owl)")
    ap.add_argument("--baseline", help="another owl program measured in the same rounds")
    ap.add_argument("--glibc-baseline", action="store_true",
                    help="also run this owl with glibc's allocator defaults (MALLOC_ARENA_MAX=8 x cores, glibc's own "
                         "value, which makes owl leave its batch allocator settings off) in the same rounds")
    ap.add_argument("--sizes", default="1000000,10000000", help="input sizes in events")
    ap.add_argument("--jobs", default="1,2", help="-j values")
    ap.add_argument("--runs", type=int, default=3, help="rounds (best of)")
    ap.add_argument("--only", choices=["fsl", "events"], help="one command only")
    ap.add_argument("--work", default="/tmp/owl_data_bench", help="scratch folder (10 M events: ~8 GB)")
    ap.add_argument("--no-compare", action="store_true")
    ap.add_argument("--no-bound", action="store_true", help="skip the dd row (page-cache write of the fsl output's bytes)")
    ap.add_argument("--decode", metavar="DIR", help="also run decode_bench on these videos")
    ap.add_argument("--decode-args", default="", help="extra decode_bench arguments")
    ap.add_argument("--startup", type=int, default=10, metavar="N",
                    help="rounds of `owl --help` against `owl-full --help` (start-up with and without libtorch); 0 skips")
    ap.add_argument("--loader", metavar="DIR", help="also run the frame loader bench on these videos (e.g. VIDEOS/optimized)")
    ap.add_argument("--loader-args", default="", help="extra data_frame_loader_bench arguments")
    a = ap.parse_args()
    owl = a.owl or os.path.join(a.build, "apps", "owl", "owl")
    programs = [("owl", owl)] + ([("baseline", a.baseline)] if a.baseline else []) + \
        ([("glibc", owl)] if a.glibc_baseline else [])
    glibc_env = {"MALLOC_ARENA_MAX": str(8 * (os.cpu_count() or 1))}
    sizes = [int(s) for s in a.sizes.split(",") if s]
    jobs = [int(j) for j in a.jobs.split(",") if j]
    os.makedirs(a.work, exist_ok=True)
    print("machine: %d cores, load average %s at start; owl %s" % (os.cpu_count(), loadavg(), owl))

    commands = [] if a.only == "events" else ["fsl"]
    if a.only != "fsl":
        commands.append("events")
    inputs = {}
    for n in sizes:
        if "fsl" in commands:
            path = os.path.join(a.work, "synth_%d.jsonl" % n)
            if not os.path.exists(path):
                print("generating %s" % path, flush=True)
                subprocess.run([owl, "data", "synth", "-n", str(n), "-o", path + ".tmp"], check=True, stdout=subprocess.DEVNULL)
                os.rename(path + ".tmp", path)
            inputs[("fsl", n)] = path
        if "events" in commands:
            path = os.path.join(a.work, "rec_%d" % n)
            if not os.path.exists(path):
                print("generating %s" % path, flush=True)
                gen = os.path.join(a.build, "bench", "data", "data_make_recordings")
                subprocess.run([gen, path + ".tmp", str(n)], check=True, stdout=subprocess.DEVNULL)
                os.rename(path + ".tmp", path)
            inputs[("events", n)] = path

    configs = [(c, n, j, name, prog) for c in commands for n in sizes for j in jobs for name, prog in programs]
    if "fsl" in commands and sizes and not a.no_bound:
        # The bound: `dd` writing as many bytes as the fsl output's two arrays into the same folder (page
        # cache), a fresh process in the same rounds. One core cannot write the dataset faster than this.
        at = max(i for i, cfg in enumerate(configs) if cfg[0] == "fsl")
        configs[at + 1:at + 1] = [("write", n, 1, "dd-bound", "dd") for n in sizes]
    out_bytes = {}
    best = {}
    first_out = {}
    for r in range(a.runs):
        for (c, n, j, name, prog) in configs:
            out = os.path.join(a.work, "out_%s_%d_%s_j%d" % (c, n, name, j))
            shutil.rmtree(out, ignore_errors=True)
            if c == "write":
                os.makedirs(out, exist_ok=True)
                mib = (out_bytes[n] + (1 << 20) - 1) >> 20
                cmd = ["dd", "if=/dev/zero", "of=" + os.path.join(out, "bound.bin"), "bs=1M", "count=%d" % mib]
            elif c == "fsl":
                cmd = [prog, "data", "fsl", inputs[(c, n)], "-o", out, "-j", str(j)]
            else:
                cmd = [prog, "data", "events", inputs[(c, n)], "-o", out, "--no-check-media", "-j", str(j)]
            wall, cpu, rss, rc, text, (usr, sy, faults) = run(cmd, extra_env=glibc_env if name == "glibc" else None)
            if rc != 0:
                sys.exit("%s failed (rc %d):\n%s" % (" ".join(cmd), rc, text[-2000:]))
            key = (c, n, j, name)
            if key not in best or wall < best[key][0]:
                best[key] = (wall, cpu, rss, usr, sy, faults)
            if c == "fsl" and n not in out_bytes:
                out_bytes[n] = sum(os.path.getsize(os.path.join(out, f)) for f in ("tokens.npy", "attention_mask.npy"))
            print("round %d: %-6s %9d events  %-8s -j %d: %7.2f s wall, %6.2f s cpu (%.2f user, %.2f sys), %7.1f MiB peak, "
                  "%d page faults, load %s" % (r + 1, c, n, name, j, wall, cpu, usr, sy, rss, faults, loadavg()), flush=True)
            if r == 0 and n <= 1000000 and not a.no_compare and c != "write":
                files = ["tokens.npy", "attention_mask.npy", "sequences.jsonl", "episodes.jsonl", "meta.json"] if c == "fsl" \
                    else ["episodes.jsonl", "train/events.jsonl", "test/events.jsonl"]
                ref = first_out.setdefault((c, n), out)
                if ref != out:
                    for f in files:
                        if not filecmp.cmp(os.path.join(ref, f), os.path.join(out, f), shallow=False):
                            sys.exit("output differs: %s vs %s (%s)" % (ref, out, f))
                    print("        output identical to %s" % os.path.basename(ref))
                continue  # keep the first output for comparisons
            shutil.rmtree(out, ignore_errors=True)

    print("\nbest of %d (interleaved), load average %s at the end:" % (a.runs, loadavg()))
    print("%-7s %10s %-9s %3s %9s %12s %9s %7s %7s %10s %8s %s" % (
        "command", "events", "program", "-j", "wall s", "events/s", "cpu s", "user s", "sys s", "peak MiB", "faults",
        "ratio"))
    for (c, n, j, name, prog) in configs:
        wall, cpu, rss, usr, sy, faults = best[(c, n, j, name)]
        notes = []
        if a.baseline and name == "owl":
            notes.append("%.2fx baseline" % (best[(c, n, j, "baseline")][0] / wall))
        if a.glibc_baseline and name == "owl":
            notes.append("%.2fx glibc defaults" % (best[(c, n, j, "glibc")][0] / wall))
        if c == "write":
            notes.append("(%.0f MB written; fsl -j 1 at %.0f%% of this bound)" % (
                out_bytes[n] / 1e6, 100.0 * wall / best[(c.replace("write", "fsl"), n, jobs[0], "owl")][0]))
        elif j != jobs[0]:
            notes.append("%.2fx -j %d" % (best[(c, n, jobs[0], name)][0] / wall, jobs[0]))
        ratio = ", ".join(notes)
        print("%-7s %10d %-9s %3d %9.2f %10.2f M %9.2f %7.2f %7.2f %10.1f %8d %s" % (
            c, n, name, j, wall, n / wall / 1e6, cpu, usr, sy, rss, faults, ratio))
    for key, out in first_out.items():
        shutil.rmtree(out, ignore_errors=True)

    if a.startup > 0:
        # Start-up: `owl` (no libtorch, no MuJoCo) against `owl-full` (everything; what `owl` was before the
        # split), each `--help` as a fresh process, interleaved rounds.
        full = os.path.join(os.path.dirname(owl), "owl-full")
        progs = [("owl", owl)] + ([("owl-full", full)] if os.path.exists(full) else [])
        times = {name: [] for name, _ in progs}
        for _ in range(a.startup):
            for name, prog in progs:
                wall, cpu, rss, rc, text, _ = run([prog, "--help"])
                if rc != 0:
                    sys.exit("%s --help failed (rc %d)" % (prog, rc))
                times[name].append((wall, cpu, rss))
        print("\nstart-up, `PROGRAM --help`, best / median of %d interleaved rounds, load average %s:" % (a.startup, loadavg()))
        for name, _ in progs:
            t = sorted(times[name])
            print("%-9s %7.3f s / %7.3f s wall, %6.3f s cpu (best), %7.1f MiB peak" % (
                name, t[0][0], t[len(t) // 2][0], min(x[1] for x in t), t[0][2]))
        if len(progs) == 2:
            print("owl-full / owl (best wall): %.1fx" % (sorted(times["owl-full"])[0][0] / sorted(times["owl"])[0][0]))

    if a.decode:
        cmd = [os.path.join(a.build, "bench", "media", "decode_bench"), "--dir", a.decode] + a.decode_args.split()
        print("\n$ " + " ".join(cmd) + "   (fresh process, default allocator)", flush=True)
        wall, cpu, rss, rc, text, _ = run(cmd)
        print(text + "(peak %.1f MiB, load average %s)" % (rss, loadavg()))
    if a.loader:
        cmd = [os.path.join(a.build, "bench", "data", "data_frame_loader_bench"), "--videos", a.loader] + a.loader_args.split()
        print("\n$ " + " ".join(cmd) + "   (fresh process, default allocator)", flush=True)
        wall, cpu, rss, rc, text, _ = run(cmd)
        print(text + "(peak %.1f MiB, load average %s)" % (rss, loadavg()))


if __name__ == "__main__":
    main()
