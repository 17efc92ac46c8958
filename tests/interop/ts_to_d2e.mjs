// Interop test: files written by @mcap/core's McapWriter (chunked with zstd, lz4
// and no compression, and unchunked) must be read by d2e's indexed Reader and
// StreamReader with exactly the content that was written.
//   node ts_to_d2e.mjs path/to/mcap_interop_tool WORKDIR
import { mkdirSync, writeFileSync } from "node:fs";
import { join } from "node:path";
import { Content, compare, fail, loadMcap, readIndexed, readStreamed, run } from "./canonical.mjs";

const [tool, workdir] = process.argv.slice(2);
if (!tool || !workdir) fail("usage: node ts_to_d2e.mjs MCAP_INTEROP_TOOL WORKDIR");
const mcap = await loadMcap();
mkdirSync(workdir, { recursive: true });

// Deterministic pseudo-random numbers (32-bit xorshift).
function rng(seed) {
  let s = seed >>> 0 || 1;
  return () => {
    s ^= s << 13;
    s >>>= 0;
    s ^= s >>> 17;
    s ^= s << 5;
    s >>>= 0;
    return s;
  };
}
const utf8 = (s) => new TextEncoder().encode(s);

const compressors = {
  zstd: (data) => ({ compression: "zstd", compressedData: mcap.zstd.compress(data, 3) }),
  lz4: (data) => ({ compression: "lz4", compressedData: new Uint8Array(mcap.lz4js.compress(data)) }),
  none: undefined,
};

async function writeFile(path, { compression, chunked }) {
  const buffer = new mcap.core.TempBuffer();
  const writer = new mcap.core.McapWriter({
    writable: buffer,
    useChunks: chunked,
    chunkSize: 32 * 1024,
    compressChunk: compressors[compression],
  });
  const expect = new Content();
  await writer.start({ profile: "ts-interop", library: "@mcap/core interop test" });

  const schemas = [
    { name: "desktop/MouseEvent", encoding: "jsonschema", data: utf8('{"type":"object"}') },
    { name: "bin/Blob", encoding: "protobuf", data: Uint8Array.from({ length: 300 }, (_, i) => (i * 31) & 0xff) },
    { name: "nothing", encoding: "ros1msg", data: new Uint8Array(0) },
  ];
  const schemaIds = [];
  for (const s of schemas) {
    const id = await writer.registerSchema(s);
    schemaIds.push(id);
    expect.schema({ id, ...s });
  }
  const channels = [
    { schemaId: schemaIds[0], topic: "mouse", messageEncoding: "json", metadata: new Map([["rate", "1000"]]) },
    { schemaId: schemaIds[1], topic: "blobs", messageEncoding: "protobuf", metadata: new Map() },
    { schemaId: schemaIds[2], topic: "/tópico/ünicode", messageEncoding: "ros1", metadata: new Map([["ké", "vä"], ["", "empty key"]]) },
    { schemaId: 0, topic: "schemaless", messageEncoding: "application/octet-stream", metadata: new Map() },
  ];
  const channelIds = [];
  for (const ch of channels) {
    const id = await writer.registerChannel(ch);
    channelIds.push(id);
    expect.channel({ id, ...ch });
  }

  const base = 1_650_000_000_987_654_321n; // nanoseconds, beyond 2^53
  const next = rng(7);
  const n = 2500;
  for (let i = 0; i < n; i++) {
    const kind = i % 4;
    let logTime = base + BigInt(i) * 2_000_000n;
    let data;
    if (kind === 0) {
      data = utf8(JSON.stringify({ event_type: "move", x: next() % 1920, y: next() % 1080, i }));
    } else if (kind === 1) {
      const size = i % 700 === 1 ? 120_000 : next() % 2500;
      data = new Uint8Array(size);
      for (let k = 0; k < size; k++) data[k] = (k * 3 + (next() & 7)) & 0xff;
    } else if (kind === 2) {
      logTime -= 9_000_000n; // earlier than its neighbours: chunks overlap in time
      data = Uint8Array.from({ length: 256 }, (_, k) => k);
    } else {
      if (i % 3 === 0) logTime -= 2_000_000n; // same log time as the message before
      data = new Uint8Array(i % 10 === 3 ? 0 : 1 + (i % 33)).fill(i & 0xff);
    }
    const message = {
      channelId: channelIds[kind],
      sequence: i * 3,
      logTime,
      publishTime: logTime + BigInt(i % 11),
      data,
    };
    await writer.addMessage(message);
    expect.message(message);
    if (i === 800) {
      const a = {
        name: "map.bin",
        logTime: base + 3n,
        createTime: base - 10n,
        mediaType: "application/octet-stream",
        data: Uint8Array.from({ length: 5000 }, () => next() & 0xff),
      };
      await writer.addAttachment(a);
      expect.attachment(a);
      const md = { name: "session", metadata: new Map([["user", "tester"], ["os", "linux"]]) };
      await writer.addMetadata(md);
      expect.meta(md);
    }
    if (i === 1700) {
      const a = { name: "readme.md", logTime: base + 4n, createTime: 0n, mediaType: "text/markdown", data: utf8("# hi ✓\n") };
      await writer.addAttachment(a);
      expect.attachment(a);
      const md = { name: "empty", metadata: new Map() };
      await writer.addMetadata(md);
      expect.meta(md);
    }
  }
  await writer.end();
  writeFileSync(path, buffer.get());
  return { expected: expect.canonical(), n };
}

const variants = [
  { name: "zstd", compression: "zstd", chunked: true },
  { name: "lz4", compression: "lz4", chunked: true },
  { name: "none", compression: "none", chunked: true },
  { name: "unchunked", compression: "none", chunked: false },
];
let ok = true;
for (const v of variants) {
  const file = join(workdir, `ts-${v.name}.mcap`);
  const { expected, n } = await writeFile(file, v);
  const results = {
    "d2e Reader": run(tool, ["dump", file]),
    "d2e StreamReader": run(tool, ["dump", file, "--stream"]),
    // Self-check of the test's expectations (McapIndexedReader needs chunk indexes).
    [`@mcap/core ${v.chunked ? "McapIndexedReader" : "McapStreamReader"} (self-check)`]: v.chunked
      ? await readIndexed(mcap, file)
      : readStreamed(mcap, file),
  };
  for (const [reader, actual] of Object.entries(results)) {
    const same = compare(`${v.name}: ${reader}`, expected, actual);
    console.log(`${same ? "ok  " : "FAIL"} ts-${v.name}.mcap (${n} messages) read by ${reader}`);
    ok &&= same;
  }
}
if (!ok) fail("files written by @mcap/core are not read identically by d2e");
console.log("all @mcap/core-written files read identically by d2e");
