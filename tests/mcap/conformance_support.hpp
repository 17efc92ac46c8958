// Helpers for the MCAP conformance tests: the suite's JSON record form, the
// writer options a variant's features ask for, and the Git LFS pointers that
// stand in for the suite's .mcap files in ../shared (their sha256 and size let
// a test prove a byte-exact write).
#pragma once

#include "mcap/records.hpp"
#include "mcap/writer.hpp"

#include <nlohmann/json.hpp>

#include <set>
#include <string>
#include <vector>

namespace d2e::conformance {

struct Variant {
  std::string name;       // e.g. TenMessages-ch-chx-mx
  std::string json_path;  // the expected records
  std::string mcap_path;  // the LFS pointer (or real file)
  std::set<std::string> features;
  nlohmann::json records;  // "records" array
};

std::vector<Variant> load_all();

struct LfsPointer {
  std::string sha256;
  uint64_t size = 0;
  bool is_pointer = false;
};
LfsPointer read_lfs_pointer(const std::string& path);
std::string sha256_hex(const mcap::ByteBuffer& bytes);

mcap::WriterOptions writer_options(const Variant& v);
// Writes the variant's records with d2e's writer and returns the file's bytes.
mcap::ByteBuffer write_variant(const Variant& v);

// A record in the suite's JSON form: {"type": ..., "fields": [[name, value], ...]}
// with fields sorted by name, integers as strings, bytes as lists of strings.
nlohmann::json to_json(uint8_t opcode, mcap::ByteView body);

}  // namespace d2e::conformance
