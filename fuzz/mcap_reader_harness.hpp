// The body of the MCAP reader fuzz target, shared with the regression test that
// replays fuzz/regressions/* in the normal build (tests/mcap). It feeds one input
// to the StreamReader (normal and recover mode) and to the indexed Reader (normal
// and recover mode; messages in every order, attachments, metadata). Only
// mcap::Error may escape from the library; anything else (another exception, a
// crash, a sanitizer report) is a bug.
#pragma once

#include "mcap/codec.hpp"
#include "mcap/errors.hpp"
#include "mcap/reader.hpp"
#include "mcap/stream_reader.hpp"

#include <cstdint>
#include <memory>

namespace d2e::mcap_fuzz {

// Hostile chunk sizes are rejected instead of allocated.
inline constexpr uint64_t kMaxChunk = uint64_t{64} << 20;

// Returns false when the reader threw mcap::Error (which recover mode should never do).
inline bool stream(mcap::ByteView bytes, bool recover, bool expand) {
  mcap::MemorySource src(bytes, "fuzz");
  mcap::StreamOptions so;
  so.recover = recover;
  so.expand_chunks = expand;
  so.max_chunk_size = kMaxChunk;
  so.read_block = 4096;
  mcap::StreamReader sr(src, so);
  mcap::RecordRef r;
  try {
    while (sr.next(r)) {
      // Decode what a caller would decode.
      try {
        switch (r.op()) {
          case mcap::Opcode::Schema: (void)mcap::decode_schema(r.body); break;
          case mcap::Opcode::Channel: (void)mcap::decode_channel(r.body); break;
          case mcap::Opcode::Message: (void)mcap::decode_message(r.body); break;
          case mcap::Opcode::Chunk: (void)mcap::decode_chunk(r.body); break;
          case mcap::Opcode::MessageIndex: (void)mcap::decode_message_index(r.body); break;
          case mcap::Opcode::ChunkIndex: (void)mcap::decode_chunk_index(r.body); break;
          case mcap::Opcode::Attachment: (void)mcap::decode_attachment(r.body); break;
          case mcap::Opcode::AttachmentIndex: (void)mcap::decode_attachment_index(r.body); break;
          case mcap::Opcode::Statistics: (void)mcap::decode_statistics(r.body); break;
          case mcap::Opcode::Metadata: (void)mcap::decode_metadata(r.body); break;
          case mcap::Opcode::MetadataIndex: (void)mcap::decode_metadata_index(r.body); break;
          case mcap::Opcode::SummaryOffset: (void)mcap::decode_summary_offset(r.body); break;
          case mcap::Opcode::DataEnd: (void)mcap::decode_data_end(r.body); break;
          case mcap::Opcode::Header: (void)mcap::decode_header(r.body); break;
          case mcap::Opcode::Footer: (void)mcap::decode_footer(r.body); break;
          default: break;
        }
      } catch (const mcap::Error&) {
      }
    }
  } catch (const mcap::Error&) {
    return false;
  }
  return true;
}

inline void indexed(mcap::ByteView bytes, bool recover) {
  mcap::ReaderOptions ro;
  ro.recover = recover;
  ro.verify_crcs = !recover;
  ro.max_chunk_size = kMaxChunk;
  std::unique_ptr<mcap::Reader> reader;
  try {
    reader = std::make_unique<mcap::Reader>(std::make_unique<mcap::MemorySource>(bytes, "fuzz"), ro);
  } catch (const mcap::Error&) {
    return;
  }
  for (auto order : {mcap::ReadOrder::LogTime, mcap::ReadOrder::ReverseLogTime, mcap::ReadOrder::File}) {
    try {
      mcap::ReadOptions opt;
      opt.order = order;
      auto cursor = reader->messages(opt);
      mcap::MessageView v;
      uint64_t sum = 0;
      while (cursor.next(v)) {
        sum += v.message.data.size() + (v.channel ? v.channel->id : 0) + (v.schema ? v.schema->id : 0);
        if (!v.message.data.empty()) sum += v.message.data.front() + v.message.data.back();
      }
      (void)sum;
    } catch (const mcap::Error&) {
    }
  }
  // A topic filter and a time range take the other paths through the cursor.
  try {
    mcap::ReadOptions opt;
    if (!reader->channels().empty()) opt.topics = {reader->channels().begin()->second.topic};
    if (reader->statistics()) {
      opt.start_time = reader->statistics()->message_start_time + 1;
      opt.end_time = reader->statistics()->message_end_time;
    }
    auto cursor = reader->messages(opt);
    mcap::MessageView v;
    while (cursor.next(v)) {
    }
  } catch (const mcap::Error&) {
  }
  mcap::ByteBuffer storage;
  for (const auto& ai : reader->attachment_indexes()) {
    try {
      auto a = reader->read_attachment(ai, storage);
      (void)a;
    } catch (const mcap::Error&) {
    }
  }
  for (const auto& mi : reader->metadata_indexes()) {
    try {
      (void)reader->read_metadata(mi);
    } catch (const mcap::Error&) {
    }
  }
}

inline void run(const uint8_t* data, size_t size) {
  mcap::ByteView bytes(data, size);
  stream(bytes, false, true);
  stream(bytes, false, false);
  stream(bytes, true, true);
  indexed(bytes, false);
  indexed(bytes, true);
}

}  // namespace d2e::mcap_fuzz
