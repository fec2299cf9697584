// Reads an MCAP file the way the Foxglove app does (@mcap/core): every record with CRC
// validation to the footer, then by index, decoding one message of each given topic (the
// second, or the only one) with its protobuf schema. Prints one JSON object; exits 1 on any problem.
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers, protobufFromBinaryDescriptor } from "@mcap/support";
import { open, readFile } from "node:fs/promises";

const [path, ...topics] = process.argv.slice(2);
const decompressHandlers = await loadDecompressHandlers();
const stream = new McapStreamReader({ validateCrcs: true, decompressHandlers });
stream.append(await readFile(path));
const records = {};
for (let r; (r = stream.nextRecord()); ) records[r.type] = (records[r.type] ?? 0) + 1;

const fh = await open(path, "r");
const indexed = await McapIndexedReader.Initialize({
  readable: new FileHandleReadable(fh), decompressHandlers,
});
const channels = [...indexed.channelsById.values()];
const decoded = {};
const counts = {};
for (const topic of topics) {
  const channel = channels.find((c) => c.topic === topic);
  if (!channel) throw new Error(`no channel ${topic}`);
  const schema = indexed.schemasById.get(channel.schemaId);
  const type = protobufFromBinaryDescriptor(schema.data).lookupType(schema.name);
  let n = 0;
  let last = -1n;
  for await (const m of indexed.readMessages({ topics: [topic] })) {
    if (m.logTime < last) throw new Error(`${topic}: log times go back`);
    last = m.logTime;
    // the second message (the first where a topic has one only)
    if (n <= 1) decoded[topic] = type.toObject(type.decode(m.data), { longs: Number });
    n++;
  }
  counts[topic] = n;
}
await fh.close();
console.log(JSON.stringify({ done: stream.done(), records, counts, decoded }));
