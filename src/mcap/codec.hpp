// Encoding and decoding of MCAP record bodies (the bytes after opcode and length).
//
// decode_*: parse a record body. Every length is checked against the bytes that
// remain before anything is allocated. Extra bytes after the known fields are
// accepted (the spec allows records to grow). On malformed input they throw
// mcap::Error whose offset is relative to the start of `body`.
//
// append_record: append a whole record (opcode, uint64 length, body) to `out`.
#pragma once

#include "mcap/records.hpp"

namespace d2e::mcap {

Header decode_header(ByteView body);
Footer decode_footer(ByteView body);
Schema decode_schema(ByteView body);
Channel decode_channel(ByteView body);
Message decode_message(ByteView body);  // data views into body
Chunk decode_chunk(ByteView body);      // records views into body
MessageIndex decode_message_index(ByteView body);
ChunkIndex decode_chunk_index(ByteView body);
Attachment decode_attachment(ByteView body);  // data views into body
AttachmentIndex decode_attachment_index(ByteView body);
Statistics decode_statistics(ByteView body);
Metadata decode_metadata(ByteView body);
MetadataIndex decode_metadata_index(ByteView body);
SummaryOffset decode_summary_offset(ByteView body);
DataEnd decode_data_end(ByteView body);

// Only the fixed-size prefix of a Chunk (times, sizes, crc, compression), without
// touching its records: used to index a file without decompressing it.
struct ChunkHeader {
  uint64_t message_start_time = 0;
  uint64_t message_end_time = 0;
  uint64_t uncompressed_size = 0;
  uint32_t uncompressed_crc = 0;
  std::string compression;
  uint64_t records_offset = 0;  // offset of the compressed records within the body
  uint64_t records_size = 0;
};
ChunkHeader decode_chunk_header(ByteView prefix, uint64_t body_length);

// True when `s` is well-formed UTF-8 (no overlong forms, surrogates or code points above
// U+10FFFF). Schema names and encodings and channel topics and encodings must be: the
// decoders above reject records whose names are not, naming the offset.
bool is_valid_utf8(std::string_view s);
// `s` with every byte that is not part of well-formed UTF-8 written as \xHH (for messages).
std::string printable(std::string_view s);

void append_record(ByteBuffer& out, const Header& r);
void append_record(ByteBuffer& out, const Footer& r);
void append_record(ByteBuffer& out, const Schema& r);
void append_record(ByteBuffer& out, const Channel& r);
void append_record(ByteBuffer& out, const Message& r);
void append_record(ByteBuffer& out, const Chunk& r);
void append_record(ByteBuffer& out, const MessageIndex& r);
void append_record(ByteBuffer& out, const ChunkIndex& r);
void append_record(ByteBuffer& out, const Attachment& r);
void append_record(ByteBuffer& out, const AttachmentIndex& r);
void append_record(ByteBuffer& out, const Statistics& r);
void append_record(ByteBuffer& out, const Metadata& r);
void append_record(ByteBuffer& out, const MetadataIndex& r);
void append_record(ByteBuffer& out, const SummaryOffset& r);
void append_record(ByteBuffer& out, const DataEnd& r);

// Encoded size of an Attachment record up to (not including) its crc field, for CRC computation.
// The CRC of an attachment covers every byte of the record body before the crc field.

}  // namespace d2e::mcap
