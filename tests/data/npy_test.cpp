// The .npy reader (data::npy::parse_header and npy::Array) on hostile files crafted here: every damage is
// a data::Error naming the file and what is wrong (never a crash, a wrap-around or an allocation the
// file does not hold), and valid files of versions 1, 2 and 3 read.
#include "data/npy.hpp"

#include "data/errors.hpp"
#include "temp_folder.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

using namespace d2e;
using namespace d2e::data;
namespace fs = std::filesystem;

namespace {

// The bytes of a .npy file: magic, version (major, minor), header length (2 bytes for 1.x, 4 otherwise,
// or `claimed_len` when given), the dict and the data.
std::string npy_bytes(int major, const std::string& dict, const std::string& data, int minor = 0,
                      int64_t claimed_len = -1) {
  std::string b = "\x93NUMPY";
  b += static_cast<char>(major);
  b += static_cast<char>(minor);
  const uint64_t n = claimed_len >= 0 ? static_cast<uint64_t>(claimed_len) : dict.size();
  for (int i = 0; i < (major == 1 ? 2 : 4); ++i) b += static_cast<char>((n >> (8 * i)) & 0xFF);
  return b + dict + data;
}

std::string dict(const std::string& descr, const std::string& shape, const std::string& order = "False") {
  return "{'descr': '" + descr + "', 'fortran_order': " + order + ", 'shape': " + shape + ", }\n";
}

std::string write(const std::string& name, const std::string& bytes) {
  const std::string path = (d2e::testing::process_temp_folder("d2e_npy_test") / name).string();
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
  return path;
}

// What Array says about the file: "" when it reads, else the error.
std::string error_of(const std::string& path) {
  try {
    npy::Array a(path);
    return "";
  } catch (const data::Error& e) {
    return e.what();
  }
}

std::string parse_error(const std::string& bytes) {
  try {
    npy::parse_header({reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size()}, "mem.npy");
    return "";
  } catch (const data::Error& e) {
    return e.what();
  }
}

}  // namespace

TEST(NpyReader, ReadsVersions1To3AndPythonStyleHeaders) {
  std::string f4(24, '\0');
  for (int i = 0; i < 6; ++i) {
    float v = static_cast<float>(i);
    std::memcpy(&f4[4 * i], &v, 4);
  }
  for (int major : {1, 2, 3}) {
    npy::Array a(write("v" + std::to_string(major) + ".npy", npy_bytes(major, dict("<f4", "(2, 3)"), f4)));
    EXPECT_EQ(a.shape(), (std::vector<int64_t>{2, 3}));
    EXPECT_EQ(a.item_size(), 4u);
    EXPECT_EQ(a.as<float>("<f4")[5], 5.0f);
    EXPECT_THROW(a.as<uint8_t>("|u1"), data::Error);
  }
  // Keys in another order, double quotes, Python 2 longs, no trailing comma; a 0-d and an empty array.
  npy::Array b(write("py2.npy", npy_bytes(1, R"({"shape": (2L, 3L), "fortran_order": False, "descr": "|u1"})",
                                          std::string(6, '\x07'))));
  EXPECT_EQ(b.shape(), (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(b.as<uint8_t>("|u1")[5], 7);
  EXPECT_EQ(npy::Array(write("scalar.npy", npy_bytes(1, dict("<i8", "()"), std::string(8, '\0')))).count(), 1u);
  EXPECT_EQ(npy::Array(write("empty.npy", npy_bytes(1, dict("<f4", "(0, 5)"), ""))).count(), 0u);
  // The writer's files read back.
  const std::string w = (d2e::testing::process_temp_folder("d2e_npy_test") / "w.npy").string();
  {
    npy::Writer out(w, "<i4", {3, 1}, 4);
    auto* p = static_cast<int32_t*>(out.data());
    p[0] = 1, p[1] = 2, p[2] = 3;
    out.commit();
  }
  EXPECT_EQ(npy::Array(w).as<int32_t>("<i4")[2], 3);
}

// Issue 28 items 14 and 23: headers that lie about the data, a bad version or a bad shape.
TEST(NpyReader, HostileHeadersAreErrorsNamingTheFile) {
  struct Case {
    std::string name, bytes, expect;
  };
  const std::string f4x6(24, '\0');
  const std::vector<Case> cases = {
      {"short.npy", "\x93NUMPY\x01", "7 bytes: too short for a .npy file"},
      {"magic.npy", npy_bytes(1, dict("<f4", "(2, 3)"), f4x6).replace(1, 5, "NUMPZ"), "not a .npy file (bad magic)"},
      // version byte 9 (the old reader took a 4-byte length of whatever followed and allocated 6.5 GB)
      {"v9.npy", npy_bytes(9, dict("<f4", "(2, 3)"), f4x6), "unsupported .npy version 9.0"},
      {"v1minor.npy", npy_bytes(1, dict("<f4", "(2, 3)"), f4x6, 5), "unsupported .npy version 1.5"},
      // a 12-byte file whose header claims 4 GB (the old reader allocated 4.4 GB)
      {"huge_len.npy", npy_bytes(2, "", "", 0, 0xFFFFFFFFll), "truncated .npy header: it claims 4294967295 bytes"},
      {"v2short.npy", std::string("\x93NUMPY\x02\x00\x10\x00", 10), "truncated .npy header (version 2 needs 12)"},
      // shape (4, x): the old reader said "stoll"
      {"shape_x.npy", npy_bytes(1, dict("<f4", "(4, x)"), f4x6), "shape: expected a non-negative integer or ')'"},
      {"shape_neg.npy", npy_bytes(1, dict("<f4", "(-4,)"), f4x6), "shape: expected a non-negative integer"},
      {"shape_big.npy", npy_bytes(1, dict("<f4", "(99999999999999999999,)"), f4x6), "larger than 2^63 - 1"},
      {"shape_open.npy", npy_bytes(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3", f4x6),
       "shape: expected ',' or ')', found the end of the header"},
      {"overflow.npy", npy_bytes(1, dict("<f4", "(4294967296, 4294967296)"), f4x6), "has more than 2^64 elements"},
      {"overflow_bytes.npy", npy_bytes(1, dict("<f8", "(4611686018427387904,)"), f4x6), "needs more than 2^64 bytes"},
      // (T, 500000000) with no data (the old reader allocated 8 GB)
      {"no_data.npy", npy_bytes(1, dict("<f4", "(4, 500000000)"), ""),
       "the file holds 0 data bytes, but shape (4, 500000000) of <f4 needs 8000000000 (truncated"},
      {"extra.npy", npy_bytes(1, dict("|u1", "(2,)"), "abc"), "holds 3 data bytes, but shape (2,) of |u1 needs 2"},
      {"dtype_obj.npy", npy_bytes(1, dict("|O", "(2,)"), "ab"), "descr: unsupported dtype '|O'"},
      {"dtype_str.npy", npy_bytes(1, dict("<U5", "(2,)"), "ab"), "descr: unsupported dtype '<U5'"},
      {"dtype_f3.npy", npy_bytes(1, dict("<f3", "(2,)"), "ab"), "descr: unsupported dtype '<f3'"},
      {"structured.npy", npy_bytes(1, "{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (1,), }", "abcd"),
       "structured dtypes are not supported"},
      {"fortran.npy", npy_bytes(1, dict("<f4", "(2, 3)", "True"), f4x6), "Fortran-order arrays are not supported"},
      {"order_bad.npy", npy_bytes(1, dict("<f4", "(2, 3)", "Maybe"), f4x6), "expected True or False"},
      {"no_shape.npy", npy_bytes(1, "{'descr': '<f4', 'fortran_order': False}", f4x6), "lacks 'shape'"},
      {"twice.npy", npy_bytes(1, "{'descr': '<f4', 'descr': '<f4', 'fortran_order': False, 'shape': (6,)}", f4x6),
       "key 'descr' given twice"},
      {"extra_key.npy", npy_bytes(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (6,), 'x': 1}", f4x6),
       "unexpected key 'x'"},
      {"trailing.npy", npy_bytes(1, dict("<f4", "(6,)") + "junk", f4x6), "expected only padding after the header dict"},
      {"unterminated.npy", npy_bytes(1, "{'descr': '<f4", f4x6), "unterminated string in descr"},
      {"not_dict.npy", npy_bytes(1, "[1, 2]", f4x6), "expected '{' starting the header dict"},
      {"empty_header.npy", npy_bytes(1, "", f4x6), "found the end of the header"},
  };
  for (const auto& c : cases) {
    const std::string path = write(c.name, c.bytes);
    const std::string e = error_of(path);
    EXPECT_NE(e.find(path + ": "), std::string::npos) << c.name << ": " << e;
    EXPECT_NE(e.find(c.expect), std::string::npos) << c.name << ": got '" << e << "', wanted '" << c.expect << "'";
    EXPECT_EQ(e.find("stoll"), std::string::npos) << e;
    // parse_header on the bytes says the same (without a file; it never reads outside them).
    if (c.bytes.size() >= 10) {
      EXPECT_NE(parse_error(c.bytes).find(c.expect), std::string::npos) << c.name;
    }
  }
  // Byte offsets point into the header: (4, x) has its 'x' at byte 10 + the dict's offset of it.
  const std::string d = dict("<f4", "(4, x)");
  EXPECT_NE(parse_error(npy_bytes(1, d, f4x6)).find(fmt::format("at byte {}:", 10 + d.find('x'))), std::string::npos)
      << parse_error(npy_bytes(1, d, f4x6));
  // Not a regular file; missing.
  EXPECT_NE(error_of(d2e::testing::process_temp_folder("d2e_npy_test").string()).find("not a regular file"),
            std::string::npos);
  EXPECT_NE(error_of("/nonexistent/a.npy").find("/nonexistent/a.npy: cannot open"), std::string::npos);
}
