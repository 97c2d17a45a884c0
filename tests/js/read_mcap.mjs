// An independent reader for the recordings: @mcap/core (the TypeScript MCAP library Foxglove uses)
// under Node, zstd through fzstd, lz4 (the recordings' chunks since issue 24) through lz4js. Usage: node read_mcap.mjs FILE.mcap  (module folder in NODE_PATH-less
// setups: run with the working directory holding node_modules, or set MCAP_NODE_MODULES).
//
// 1. Streams every record with CRC validation on (chunk CRCs), counting messages per channel and
//    keeping schemas, channels, the Statistics, DataEnd and Footer records.
// 2. Recomputes the data-section CRC (file start up to the DataEnd record) and the summary-section CRC
//    (summary start through the Footer's summary_offset_start field) with zlib.crc32.
// 3. Reads the file again through the index (McapIndexedReader) and counts messages per channel.
// Prints one JSON object; exits 1 when a check fails, 2 when the file cannot be read at all.

import { readFileSync } from "node:fs";
import { createRequire } from "node:module";
import path from "node:path";
import zlib from "node:zlib";

const modules = process.env.MCAP_NODE_MODULES ?? path.join(process.cwd(), "node_modules");
const require = createRequire(path.join(modules, "noop.js"));
const { McapStreamReader, McapIndexedReader } = require("@mcap/core");
const fzstd = require("fzstd");
const lz4js = require("lz4js");

const decompressHandlers = {
  zstd: (data, size) => fzstd.decompress(data, new Uint8Array(Number(size))),
  lz4: (data, size) => Uint8Array.from(lz4js.decompress(data, Number(size))),
};

function crc32(bytes) {
  return zlib.crc32(bytes) >>> 0;
}

async function main() {
  const file = process.argv[2];
  const bytes = new Uint8Array(readFileSync(file));
  const failures = [];

  // 1. streamed, CRC-checked
  const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  stream.append(bytes);
  const schemas = {};
  const channels = {};
  const streamCounts = {};
  const logTimes = {};
  let statistics;
  let dataEnd;
  let footer;
  let attachments = 0;
  let metadata = [];
  let dataEndOffset = -1;
  for (let record; (record = stream.nextRecord()); ) {
    switch (record.type) {
      case "Schema":
        schemas[record.id] = { name: record.name, encoding: record.encoding };
        break;
      case "Channel":
        channels[record.id] = { topic: record.topic, schemaId: record.schemaId, messageEncoding: record.messageEncoding };
        break;
      case "Message": {
        const id = String(record.channelId);
        streamCounts[id] = (streamCounts[id] ?? 0) + 1;
        (logTimes[id] ??= []).push(Number(record.logTime));
        break;
      }
      case "Statistics":
        statistics = record;
        break;
      case "DataEnd":
        dataEnd = record;
        break;
      case "Footer":
        footer = record;
        break;
      case "Attachment":
        attachments += 1;
        break;
      case "Metadata":
        metadata.push(record.name);
        break;
      default:
        break;
    }
  }
  if (!stream.done()) failures.push("stream reader did not reach the end of a complete file");
  if (!statistics) failures.push("no Statistics record");
  if (!footer) failures.push("no Footer record");

  // 2. section CRCs, recomputed
  let dataCrcOk = null;
  let summaryCrcOk = null;
  if (dataEnd && footer) {
    // DataEnd: opcode 0x0F, u64 length 4, u32 crc. Find it just before the summary section.
    const summaryStart = Number(footer.summaryStart);
    const footerStart = bytes.length - 8 - (1 + 8 + 8 + 8 + 4);
    dataEndOffset = (summaryStart > 0 ? summaryStart : footerStart) - (1 + 8 + 4);
    if (bytes[dataEndOffset] !== 0x0f) failures.push(`no DataEnd record at offset ${dataEndOffset}`);
    if (dataEnd.dataSectionCrc !== 0) {
      dataCrcOk = crc32(bytes.subarray(0, dataEndOffset)) === dataEnd.dataSectionCrc;
      if (!dataCrcOk) failures.push("data section CRC mismatch");
    }
    if (footer.summaryCrc !== 0 && summaryStart > 0) {
      summaryCrcOk = crc32(bytes.subarray(summaryStart, bytes.length - 8 - 4)) === footer.summaryCrc;
      if (!summaryCrcOk) failures.push("summary section CRC mismatch");
    }
  }

  // 3. through the index
  const readable = {
    size: async () => BigInt(bytes.length),
    read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
  };
  const indexed = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  const indexCounts = {};
  for await (const message of indexed.readMessages({ validateCrcs: true })) {
    const id = String(message.channelId);
    indexCounts[id] = (indexCounts[id] ?? 0) + 1;
  }
  const statsCounts = {};
  if (statistics) {
    for (const [id, count] of statistics.channelMessageCounts) statsCounts[String(id)] = Number(count);
    const total = Object.values(streamCounts).reduce((a, b) => a + b, 0);
    if (Number(statistics.messageCount) !== total) failures.push(`Statistics messageCount ${statistics.messageCount} != ${total}`);
  }
  const topics = {};
  for (const [id, channel] of Object.entries(channels)) {
    const schema = schemas[channel.schemaId];
    const counts = [streamCounts[id] ?? 0, indexCounts[id] ?? 0, statsCounts[id] ?? 0];
    if (counts[0] !== counts[1] || counts[0] !== counts[2]) {
      failures.push(`${channel.topic}: stream ${counts[0]}, index ${counts[1]}, statistics ${counts[2]} messages`);
    }
    topics[channel.topic] = {
      schema: schema ? schema.name : "",
      schemaEncoding: schema ? schema.encoding : "",
      messageEncoding: channel.messageEncoding,
      count: counts[0],
      firstLogTime: logTimes[id] ? logTimes[id][0] : null,
      lastLogTime: logTimes[id] ? logTimes[id][logTimes[id].length - 1] : null,
    };
  }
  const out = {
    ok: failures.length === 0,
    failures,
    topics,
    messageCount: statistics ? Number(statistics.messageCount) : null,
    messageStartTime: statistics ? Number(statistics.messageStartTime) : null,
    messageEndTime: statistics ? Number(statistics.messageEndTime) : null,
    chunkCount: statistics ? statistics.chunkCount : null,
    attachments,
    metadata,
    dataCrcOk,
    summaryCrcOk,
  };
  process.stdout.write(JSON.stringify(out) + "\n");
  process.exit(out.ok ? 0 : 1);
}

main().catch((error) => {
  process.stdout.write(JSON.stringify({ ok: false, failures: [String(error && error.stack ? error.stack : error)] }) + "\n");
  process.exit(2);
});
