// mcap_vs_foxglove, d2e half: d2e's MCAP writer and readers (see common.hpp).
#include "common.hpp"
#include "mcap/codec.hpp"
#include "mcap/reader.hpp"
#include "mcap/source.hpp"
#include "mcap/stream_reader.hpp"
#include "mcap/writer.hpp"

#include <map>
#include <stdexcept>

namespace d2e {}
using namespace d2e;

namespace mcap_compare::d2e_side {

void write(const Workload& w, const std::string& path) {
  mcap::WriterOptions o;  // all indexes, CRCs and the summary on (the defaults)
  o.compression = mcap::Compression::Zstd;
  o.compression_level = w.zstd_level;
  o.chunk_size = w.chunk_size;
  mcap::Writer wr(path, o);
  std::vector<uint16_t> ids;
  for (const auto& c : w.channels) {
    uint16_t s = wr.add_schema(c.schema_name, "jsonschema",
                               mcap::ByteBuffer(c.schema_data.begin(), c.schema_data.end()));
    ids.push_back(wr.add_channel(c.topic, "json", s));
  }
  uint32_t seq = 0;
  for (const auto& m : w.messages) {
    const auto* p = reinterpret_cast<const uint8_t*>(m.data.data());
    wr.write(ids[m.channel], m.log_time, mcap::ByteView(p, m.data.size()), seq++);
  }
  wr.close();
}

ReadResult read_indexed(const std::string& path, bool verify_crcs) {
  mcap::ReaderOptions ro;
  ro.verify_crcs = verify_crcs;
  mcap::Reader r(path, ro);
  auto cursor = r.messages();
  mcap::MessageView v;
  ReadResult res;
  while (cursor.next(v)) {
    ++res.messages;
    res.checksum += message_hash(v.message.log_time, v.message.data.data(), v.message.data.size(),
                                 v.channel->topic.size());
  }
  return res;
}

ReadResult read_streamed(const std::string& path, bool verify_crcs) {
  mcap::FileSource src(path);
  mcap::StreamOptions so;
  so.verify_crcs = verify_crcs;
  mcap::StreamReader sr(src, so);
  std::map<uint16_t, size_t> topic_size;
  mcap::RecordRef rec;
  ReadResult res;
  while (sr.next(rec)) {
    if (rec.op() == mcap::Opcode::Channel) {
      mcap::Channel c = mcap::decode_channel(rec.body);
      topic_size[c.id] = c.topic.size();
      continue;
    }
    if (rec.op() != mcap::Opcode::Message) continue;
    mcap::Message m = mcap::decode_message(rec.body);
    ++res.messages;
    res.checksum += message_hash(m.log_time, m.data.data(), m.data.size(), topic_size[m.channel_id]);
  }
  return res;
}

}  // namespace mcap_compare::d2e_side
