// Reads an OWAMcap file with @mcap/core (the TypeScript reference reader) and
// checks that the header profile is "owa", every schema is jsonschema, every
// channel json, and every payload parses as JSON that fits its schema
// (required properties present, no properties outside the schema, integer /
// string / boolean / array types as declared).
//   node owamcap_check.cjs NODE_MODULES_DIR FILE.mcap
"use strict";
const path = require("node:path");
const fs = require("node:fs");
const { createRequire } = require("node:module");

const [nodeModules, file] = process.argv.slice(2);
const req = createRequire(path.join(nodeModules, "noop.js"));
const core = req("@mcap/core");
const support = req("@mcap/support");

function typeOk(value, schema, defs) {
  if (schema.$ref) return typeOk(value, defs[schema.$ref.split("/").pop()], defs);
  if (schema.anyOf) return schema.anyOf.some((s) => typeOk(value, s, defs));
  if (schema.enum && !schema.enum.includes(value)) return false;
  switch (schema.type) {
    case "integer": return typeof value === "number" && Number.isInteger(value) || typeof value === "bigint";
    case "string": return typeof value === "string";
    case "boolean": return typeof value === "boolean";
    case "null": return value === null;
    case "array":
      if (!Array.isArray(value)) return false;
      if (schema.prefixItems) return value.length === schema.prefixItems.length && value.every((v, i) => typeOk(v, schema.prefixItems[i], defs));
      if (schema.items) return value.every((v) => typeOk(v, schema.items, defs));
      return true;
    case "object": return fitsObject(value, schema, defs) === null;
    default: return true;
  }
}

function fitsObject(obj, schema, defs) {
  if (typeof obj !== "object" || obj === null || Array.isArray(obj)) return "not an object";
  for (const r of schema.required ?? []) if (!(r in obj)) return `missing required property ${r}`;
  for (const [k, v] of Object.entries(obj)) {
    const p = schema.properties?.[k];
    if (!p) {
      if (schema.additionalProperties === false) return `property ${k} is not in the schema`;
      continue;
    }
    if (!typeOk(v, p, defs)) return `property ${k} does not fit ${JSON.stringify(p).slice(0, 80)}`;
  }
  return null;
}

(async () => {
  const decompressHandlers = await support.loadDecompressHandlers();
  const bytes = fs.readFileSync(file);
  const readable = {
    size: async () => BigInt(bytes.length),
    read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
  };
  const reader = await core.McapIndexedReader.Initialize({ readable, decompressHandlers });
  if (reader.header.profile !== "owa") throw new Error(`profile is ${reader.header.profile}`);
  const schemas = new Map();
  for (const [id, s] of reader.schemasById) {
    if (s.encoding !== "jsonschema") throw new Error(`schema ${s.name} has encoding ${s.encoding}`);
    schemas.set(id, JSON.parse(new TextDecoder().decode(s.data)));
  }
  let n = 0;
  for await (const m of reader.readMessages()) {
    const ch = reader.channelsById.get(m.channelId);
    if (ch.messageEncoding !== "json") throw new Error(`channel ${ch.topic} has encoding ${ch.messageEncoding}`);
    const schema = schemas.get(ch.schemaId);
    const obj = JSON.parse(new TextDecoder("utf-8", { fatal: true }).decode(m.data));
    const err = fitsObject(obj, schema, schema.$defs ?? {});
    if (err) throw new Error(`${ch.topic} at ${m.logTime}: ${err}: ${new TextDecoder().decode(m.data)}`);
    ++n;
  }
  const meta = [];
  for await (const md of reader.readMetadata()) meta.push(md.name);
  console.log(JSON.stringify({ messages: n, schemas: schemas.size, metadata: meta }));
})().catch((e) => {
  console.error(`owamcap_check: ${e.message}`);
  process.exit(1);
});
