#!/usr/bin/env python3
"""Per-game figures of a recorded corpus, from its manifest.json (what `owl corpus record` measured while it ran).

  bench/corpus/corpus_summary.py CORPUS_DIR [--frames OUT.jpg] [--at SECONDS]

Prints, per game: usable episodes / attempts, gameplay minutes, CPU seconds per gameplay second by component (game,
Xvfb, recorder = grabber + encoder + input + writer, player), dropped frames, repeated-frame fraction, the most
episodes that ran at once beside it, and the whole corpus's gameplay-min per wall-min. With --frames, one frame of
each game (the first usable episode, at --at seconds, default 30) tiled into one image by ffmpeg (3 per row, 320x240
each). Python 3 standard library + the ffmpeg program (only for --frames).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("corpus")
    ap.add_argument("--frames", help="write one frame per game, tiled, to this image (needs ffmpeg)")
    ap.add_argument("--at", type=float, default=30.0, help="time of the frame in the episode (s)")
    a = ap.parse_args()
    path = os.path.join(a.corpus, "manifest.json")
    try:
        m = json.load(open(path))
    except (OSError, ValueError) as e:
        sys.exit("%s: not a corpus manifest (%s)" % (path, e))
    eps = m.get("episodes", [])
    games = sorted({e["game"] for e in eps if "game" in e})
    comps = ["game", "xvfb", "recorder", "player"]
    print("# %s: preset %s, %d episodes, %.1f gameplay-min in %.1f wall-min = %.2f gameplay-min per wall-min; -j %s; "
          "lowered: %s" % (a.corpus, m.get("preset") or "-", len(eps), m.get("gameplay_s", 0) / 60,
                           m.get("wall_s", 0) / 60, m.get("gameplay_s", 0) / max(m.get("wall_s", 0), 1e-9),
                           m.get("parallel"), json.dumps(m.get("parallel_by_game", {}))))
    print("| game | ok / episodes | attempts | gameplay min | CPU s per gameplay s: game | Xvfb | recorder | player "
          "| dropped frames | repeated (mean) | at once (max) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    first_ok = {}
    for g in games:
        ge = [e for e in eps if e.get("game") == g]
        ok = [e for e in ge if e.get("status") == "ok"]
        if ok:
            first_ok[g] = ok[0]
        attempts = sum(len(e.get("failed_attempts", [])) + 1 for e in ge)
        play = sum(e.get("duration_s", 0) for e in ok)
        cpu = {c: sum(e.get("cpu_s", {}).get(c, 0) for e in ok) / max(play, 1e-9) for c in comps}
        drops = sum(e.get("drops", 0) for e in ok)
        rep = sum(e.get("repeated_fraction", 0) for e in ok) / max(len(ok), 1)
        par = max((e.get("parallel", 0) for e in ok), default=0)
        print("| %s | %d / %d | %d | %.1f | %.3f | %.3f | %.3f | %.4f | %d | %.1f %% | %d |" % (
            g, len(ok), len(ge), attempts, play / 60, cpu["game"], cpu["xvfb"], cpu["recorder"], cpu["player"], drops,
            100 * rep, par))
    for e in eps:
        if e.get("status") != "ok":
            print("%s: %s: %s" % (e.get("status"), e.get("id"), (e.get("error") or "")[:200].replace("\n", " ")))
        for f in e.get("failed_attempts", []):
            print("failed attempt %s of %s: %s" % (f.get("attempt"), e.get("id"),
                                                  (f.get("error") or "")[:160].replace("\n", " ")))
    if a.frames:
        tmp = tempfile.mkdtemp(prefix="d2e_frames_")
        tiles = []
        for g in games:
            if g not in first_ok:
                continue
            mkv = os.path.join(a.corpus, first_ok[g]["files"]["mkv"])
            png = os.path.join(tmp, g + ".png")
            label = "drawtext=text='%s':x=6:y=6:fontcolor=white:box=1:boxcolor=black@0.6:fontsize=16" % g
            cmd = ["ffmpeg", "-v", "error", "-y", "-ss", str(a.at), "-i", mkv, "-frames:v", "1", "-vf",
                   "scale=320:240," + label, png]
            if subprocess.run(cmd).returncode != 0:  # drawtext needs a font: without one, no label
                cmd[cmd.index("-vf") + 1] = "scale=320:240"
                subprocess.run(cmd, check=True)
            tiles.append(png)
        n = len(tiles)
        if n == 0:
            sys.exit("no usable episode to take a frame from")
        cols = min(3, n)
        layout = "|".join("%s_%s" % ("+".join(["w0"] * (i % cols)) or "0", "+".join(["h0"] * (i // cols)) or "0")
                          for i in range(n))
        args = ["ffmpeg", "-v", "error", "-y"]
        for t in tiles:
            args += ["-i", t]
        if n == 1:
            args += ["-frames:v", "1", a.frames]
        else:
            args += ["-filter_complex", "xstack=inputs=%d:layout=%s:fill=black" % (n, layout), "-frames:v", "1",
                     "-q:v", "3", a.frames]
        subprocess.run(args, check=True)
        print("frames: %s (%s, at %.0f s)" % (a.frames, ", ".join(first_ok[g]["id"] for g in games if g in first_ok),
                                              a.at))


if __name__ == "__main__":
    main()
