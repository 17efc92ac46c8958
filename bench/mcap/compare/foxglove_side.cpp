// mcap_vs_foxglove, foxglove half: foxglove's header-only C++ MCAP library, compiled from the
// checkout given as FOXGLOVE_MCAP_DIR (nothing of it is in this repository). Only this
// translation unit sees foxglove's library (see common.hpp), and its namespace is renamed
// here to foxglove_mcap: both libraries have classes such as mcap::Channel whose inline
// members would otherwise be merged by the linker (one definition for two layouts).
#define MCAP_IMPLEMENTATION
#define mcap foxglove_mcap
#include "common.hpp"

#include <mcap/reader.hpp>
#include <mcap/writer.hpp>

#include <stdexcept>
#include <unordered_map>

namespace mcap_compare::foxglove_side {

void write(const Workload& w, const std::string& path) {
  mcap::McapWriterOptions o("");
  o.compression = mcap::Compression::Zstd;
  // foxglove's Default level is zstd level 1; the workload asks for the level both use.
  if (w.zstd_level != 1) throw std::runtime_error("foxglove's writer offers zstd levels -5, -3, 1, 5, 19 only; use 1");
  o.compressionLevel = mcap::CompressionLevel::Default;
  o.chunkSize = w.chunk_size;
  mcap::McapWriter wr;
  auto st = wr.open(path, o);
  if (!st.ok()) throw std::runtime_error(path + ": " + st.message);
  std::vector<mcap::ChannelId> ids;
  for (const auto& c : w.channels) {
    mcap::Schema s(c.schema_name, "jsonschema", c.schema_data);
    wr.addSchema(s);
    mcap::Channel ch(c.topic, "json", s.id);
    wr.addChannel(ch);
    ids.push_back(ch.id);
  }
  uint32_t seq = 0;
  for (const auto& m : w.messages) {
    mcap::Message msg;
    msg.channelId = ids[m.channel];
    msg.sequence = seq++;
    msg.logTime = m.log_time;
    msg.publishTime = m.log_time;
    msg.dataSize = m.data.size();
    msg.data = reinterpret_cast<const std::byte*>(m.data.data());
    auto ws = wr.write(msg);
    if (!ws.ok()) throw std::runtime_error(path + ": " + ws.message);
  }
  wr.close();
}

namespace {

ReadResult read(const std::string& path, mcap::ReadMessageOptions::ReadOrder order) {
  mcap::McapReader r;
  auto st = r.open(path);
  if (!st.ok()) throw std::runtime_error(path + ": " + st.message);
  mcap::ReadMessageOptions opt;
  opt.readOrder = order;
  std::string problem;
  ReadResult res;
  auto view = r.readMessages([&](const mcap::Status& s) { problem = s.message; }, opt);
  for (const auto& mv : view) {
    ++res.messages;
    res.checksum += message_hash(mv.message.logTime, reinterpret_cast<const uint8_t*>(mv.message.data),
                                 mv.message.dataSize, mv.channel->topic.size());
  }
  r.close();
  if (!problem.empty()) throw std::runtime_error(path + ": " + problem);
  return res;
}

}  // namespace

ReadResult read_indexed(const std::string& path) {
  return read(path, mcap::ReadMessageOptions::ReadOrder::LogTimeOrder);
}
ReadResult read_file_order(const std::string& path) {
  return read(path, mcap::ReadMessageOptions::ReadOrder::FileOrder);
}

}  // namespace mcap_compare::foxglove_side
