// Read an MCAP recording with the TypeScript @mcap/core reader and print a JSON summary.
// Usage: node read_mcap.mjs FILE indexed|stream
// "indexed" needs a complete file (summary + footer); "stream" reads record by record and
// stops at a truncated tail, like our Python scanner. Used by test_independent_readers.py.
import { open } from "node:fs/promises";
import { readFileSync } from "node:fs";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";

const [file, mode] = process.argv.slice(2);
const decompressHandlers = await loadDecompressHandlers();
const decoder = new TextDecoder();
const out = { mode, topics: {}, seqs: [], attachments: [], metadata: {}, rgb: [] };

function onMessage(channel, schema, message) {
  const t = (out.topics[channel.topic] ??= { schema: schema?.name ?? "", count: 0 });
  t.count += 1;
  const body = JSON.parse(decoder.decode(message.data));
  if (channel.topic.startsWith("/events/")) out.seqs.push(body.seq);
  if (channel.topic === "/camera/rgb") out.rgb.push([message.sequence, body.data.length, body.format]);
}

if (mode === "indexed") {
  const handle = await open(file, "r");
  const size = (await handle.stat()).size;
  const readable = {
    size: async () => BigInt(size),
    read: async (offset, length) => {
      const buf = new Uint8Array(Number(length));
      await handle.read(buf, 0, Number(length), Number(offset));
      return buf;
    },
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  for await (const m of reader.readMessages({ validateCrcs: true })) {
    const channel = reader.channelsById.get(m.channelId);
    onMessage(channel, reader.schemasById.get(channel.schemaId), m);
  }
  for await (const a of reader.readAttachments({ validateCrcs: true })) out.attachments.push(a.name);
  for await (const md of reader.readMetadata()) out.metadata[md.name] = Object.fromEntries(md.metadata);
  out.statistics_message_count = Number(reader.statistics?.messageCount ?? -1n);
  await handle.close();
} else {
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  reader.append(readFileSync(file));
  const schemas = new Map(), channels = new Map();
  for (let r; (r = reader.nextRecord()); ) {
    if (r.type === "Schema") schemas.set(r.id, r);
    else if (r.type === "Channel") channels.set(r.id, r);
    else if (r.type === "Message") {
      const c = channels.get(r.channelId);
      onMessage(c, schemas.get(c.schemaId), r);
    } else if (r.type === "Attachment") out.attachments.push(r.name);
    else if (r.type === "Metadata") out.metadata[r.name] = Object.fromEntries(r.metadata);
  }
  out.done = reader.done();
}
process.stdout.write(JSON.stringify(out));
