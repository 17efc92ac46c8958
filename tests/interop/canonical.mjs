// Shared helpers of the interop tests: loading @mcap/core (with a clear error when
// node_modules is missing), reading MCAP files with the reference readers, and the
// canonical JSON form that mcap_interop_tool prints (see mcap_interop_tool.cpp).
import { execFileSync } from "node:child_process";
import { readFileSync } from "node:fs";

export async function loadMcap() {
  try {
    const core = await import("@mcap/core");
    const support = await import("@mcap/support");
    const zstd = (await import("@foxglove/wasm-zstd")).default;
    await zstd.isLoaded;
    const lz4js = (await import("lz4js")).default;
    const decompressHandlers = await support.loadDecompressHandlers();
    return { core, decompressHandlers, zstd, lz4js };
  } catch (e) {
    fail(
      `cannot load the npm packages of the interop tests (${e.message}).\n` +
        "Install them with `cd tests/interop && npm install` (scripts/setup.sh does this).",
    );
  }
}

export function fail(message) {
  console.error(`FAIL: ${message}`);
  process.exit(1);
}

const hexDigits = Array.from({ length: 256 }, (_, i) => i.toString(16).padStart(2, "0"));
export function hex(bytes) {
  let s = "";
  for (let i = 0; i < bytes.length; i++) s += hexDigits[bytes[i]];
  return s;
}

function sortKeys(value) {
  if (Array.isArray(value)) return value.map(sortKeys);
  if (value && typeof value === "object") {
    const out = {};
    for (const k of Object.keys(value).sort(compareUtf8)) out[k] = sortKeys(value[k]);
    return out;
  }
  return value;
}

// nlohmann::json sorts object keys by their UTF-8 bytes; JS compares UTF-16 units.
function compareUtf8(a, b) {
  const x = Buffer.from(a, "utf8");
  const y = Buffer.from(b, "utf8");
  return Buffer.compare(x, y);
}

export function stringify(value) {
  return JSON.stringify(sortKeys(value));
}

const mapObject = (m) => Object.fromEntries(m);

// Collects what a reader saw, in the same form as Content in mcap_interop_tool.cpp.
export class Content {
  schemas = new Map();
  channels = new Map();
  messages = [];
  attachments = [];
  metadata = [];

  #addUnique(into, id, obj, what) {
    const text = stringify(obj);
    const old = into.get(id);
    if (old !== undefined && old.text !== text) fail(`two different ${what} records with id ${id}`);
    into.set(id, { obj, text });
  }
  schema(s) {
    this.#addUnique(this.schemas, s.id, { id: s.id, name: s.name, encoding: s.encoding, data: hex(s.data) }, "schema");
  }
  channel(c) {
    this.#addUnique(
      this.channels,
      c.id,
      {
        id: c.id,
        schema_id: c.schemaId,
        topic: c.topic,
        message_encoding: c.messageEncoding,
        metadata: mapObject(c.metadata),
      },
      "channel",
    );
  }
  message(m) {
    this.messages.push({
      key: [m.logTime, m.channelId, m.sequence],
      obj: {
        channel_id: m.channelId,
        sequence: m.sequence,
        log_time: m.logTime.toString(),
        publish_time: m.publishTime.toString(),
        data: hex(m.data),
      },
    });
  }
  attachment(a) {
    this.attachments.push(
      stringify({
        name: a.name,
        media_type: a.mediaType,
        log_time: a.logTime.toString(),
        create_time: a.createTime.toString(),
        data: hex(a.data),
      }),
    );
  }
  meta(m) {
    this.metadata.push(stringify({ name: m.name, metadata: mapObject(m.metadata) }));
  }

  canonical() {
    const byId = (m) => [...m.keys()].sort((a, b) => a - b).map((id) => m.get(id).obj);
    const cmp = (a, b) => (a < b ? -1 : a > b ? 1 : 0);
    const messages = [...this.messages]
      .sort((a, b) => cmp(a.key[0], b.key[0]) || cmp(a.key[1], b.key[1]) || cmp(a.key[2], b.key[2]))
      .map((m) => m.obj);
    const sortedParsed = (list) => [...list].sort(compareUtf8).map((t) => JSON.parse(t));
    return stringify({
      schemas: byId(this.schemas),
      channels: byId(this.channels),
      messages,
      attachments: sortedParsed(this.attachments),
      metadata: sortedParsed(this.metadata),
    });
  }
}

// An IReadable over bytes in memory that counts what was read.
class BytesReadable {
  constructor(bytes) {
    this.bytes = bytes;
  }
  async size() {
    return BigInt(this.bytes.length);
  }
  async read(offset, size) {
    const start = Number(offset);
    const end = start + Number(size);
    if (end > this.bytes.length) throw new Error(`read past the end (${start}+${size})`);
    return this.bytes.subarray(start, end);
  }
}

export async function readIndexed(mcap, path) {
  const bytes = new Uint8Array(readFileSync(path));
  const reader = await mcap.core.McapIndexedReader.Initialize({
    readable: new BytesReadable(bytes),
    decompressHandlers: mcap.decompressHandlers,
  });
  const c = new Content();
  for (const s of reader.schemasById.values()) c.schema(s);
  for (const ch of reader.channelsById.values()) c.channel(ch);
  let last = -1n;
  let count = 0n;
  for await (const m of reader.readMessages({ validateCrcs: true })) {
    if (m.logTime < last) fail(`${path}: McapIndexedReader yielded messages out of log-time order`);
    last = m.logTime;
    count++;
    c.message(m);
  }
  if (reader.statistics && reader.statistics.messageCount !== count)
    fail(`${path}: statistics say ${reader.statistics.messageCount} messages, McapIndexedReader yielded ${count}`);
  for await (const a of reader.readAttachments({ validateCrcs: true })) c.attachment(a);
  for await (const m of reader.readMetadata()) c.meta(m);
  return c.canonical();
}

export function readStreamed(mcap, path) {
  const bytes = new Uint8Array(readFileSync(path));
  const reader = new mcap.core.McapStreamReader({ decompressHandlers: mcap.decompressHandlers, validateCrcs: true });
  // Feed the file in pieces, as a stream would arrive.
  const c = new Content();
  const piece = 64 * 1024 + 7;
  for (let at = 0; at < bytes.length; at += piece) {
    reader.append(bytes.subarray(at, Math.min(bytes.length, at + piece)));
    for (let r; (r = reader.nextRecord()); ) {
      switch (r.type) {
        case "Schema": c.schema(r); break;
        case "Channel": c.channel(r); break;
        case "Message": c.message(r); break;
        case "Attachment": c.attachment(r); break;
        case "Metadata": c.meta(r); break;
        default: break;
      }
    }
  }
  if (!reader.done()) fail(`${path}: McapStreamReader did not reach the end of a complete file`);
  return c.canonical();
}

export function run(tool, args) {
  try {
    return execFileSync(tool, args, { encoding: "utf8", maxBuffer: 1 << 30, stdio: ["ignore", "pipe", "pipe"] }).trim();
  } catch (e) {
    fail(`${tool} ${args.join(" ")} failed: ${e.stderr || e.message}`);
  }
}

// Compares two canonical texts; on a difference, names the first differing element.
export function compare(what, expected, actual) {
  if (expected === actual) return true;
  const e = JSON.parse(expected);
  const a = JSON.parse(actual);
  let where = "";
  for (const key of ["schemas", "channels", "messages", "attachments", "metadata"]) {
    if (e[key].length !== a[key].length) {
      where = `${key}: expected ${e[key].length}, got ${a[key].length}`;
      break;
    }
    const i = e[key].findIndex((x, i) => stringify(x) !== stringify(a[key][i]));
    if (i >= 0) {
      where = `${key}[${i}]: expected ${stringify(e[key][i]).slice(0, 300)} got ${stringify(a[key][i]).slice(0, 300)}`;
      break;
    }
  }
  console.error(`MISMATCH ${what}: ${where || "different text"}`);
  return false;
}
