// Interop test: files written by d2e (mcap_interop_tool write, each compression and
// an unchunked file) must be read by @mcap/core's McapIndexedReader and
// McapStreamReader with exactly the schemas, channels, messages, attachments and
// metadata that d2e wrote, and d2e's own readers must agree.
//   node d2e_to_ts.mjs path/to/mcap_interop_tool WORKDIR
import { mkdirSync } from "node:fs";
import { join } from "node:path";
import { compare, fail, loadMcap, readIndexed, readStreamed, run } from "./canonical.mjs";

const [tool, workdir] = process.argv.slice(2);
if (!tool || !workdir) fail("usage: node d2e_to_ts.mjs MCAP_INTEROP_TOOL WORKDIR");
const mcap = await loadMcap();
mkdirSync(workdir, { recursive: true });

const variants = [
  { name: "zstd", args: ["--compression", "zstd"] },
  { name: "lz4", args: ["--compression", "lz4"] },
  { name: "none", args: ["--compression", "none"] },
  { name: "unchunked", args: ["--compression", "none", "--unchunked"] },
];
let ok = true;
for (const v of variants) {
  const file = join(workdir, `d2e-${v.name}.mcap`);
  const expectFile = join(workdir, `d2e-${v.name}.expect.json`);
  run(tool, ["write", file, ...v.args, "--expect", expectFile]);
  const expected = run("cat", [expectFile]);
  const n = JSON.parse(expected).messages.length;
  const results = {};
  // McapIndexedReader reads messages only through chunk indexes, so it cannot read
  // an unchunked file's messages (a limitation of @mcap/core, not of the file).
  if (v.name !== "unchunked") results["@mcap/core McapIndexedReader"] = await readIndexed(mcap, file);
  Object.assign(results, {
    "@mcap/core McapStreamReader": readStreamed(mcap, file),
    "d2e Reader": run(tool, ["dump", file]),
    "d2e StreamReader": run(tool, ["dump", file, "--stream"]),
  });
  for (const [reader, actual] of Object.entries(results)) {
    const same = compare(`${v.name}: ${reader}`, expected, actual);
    console.log(`${same ? "ok  " : "FAIL"} d2e-${v.name}.mcap (${n} messages) read by ${reader}`);
    ok &&= same;
  }
}
if (!ok) fail("files written by d2e are not read identically");
console.log("all d2e-written files read identically by @mcap/core");
