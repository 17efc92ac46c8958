// util/json_integer.hpp: JSON numbers become C++ integers only when they are integers that fit; nothing
// else (notably the doubles nlohmann stores for over-long literals) reaches a float-to-integer cast.
#include "util/json_integer.hpp"

#include <gtest/gtest.h>

using d2e::json_integer;
using nlohmann::json;

TEST(JsonInteger, IntegersInsideTheRange) {
  EXPECT_EQ(json_integer<int64_t>(json::parse("9223372036854775807")), INT64_MAX);
  EXPECT_EQ(json_integer<int64_t>(json::parse("-9223372036854775808")), INT64_MIN);
  EXPECT_EQ(json_integer<uint64_t>(json::parse("18446744073709551615")), UINT64_MAX);
  EXPECT_EQ(json_integer<int32_t>(json::parse("-7")), -7);
  EXPECT_EQ(json_integer<uint8_t>(json::parse("255")), 255);
}

TEST(JsonInteger, OutOfRangeFloatsAndOtherTypesAreRefused) {
  // found by fuzz_safetensors_reader: a literal past 2^64, which the parser keeps as a double
  const json huge = json::parse("115292150460684604606846976");
  ASSERT_TRUE(huge.is_number_float());
  EXPECT_FALSE(json_integer<int64_t>(huge));
  EXPECT_FALSE(json_integer<uint64_t>(huge));
  EXPECT_FALSE(json_integer<int64_t>(huge, true));
  EXPECT_FALSE(json_integer<int64_t>(json::parse("9223372036854775808")));  // 2^63, stored unsigned
  EXPECT_FALSE(json_integer<uint64_t>(json::parse("-1")));
  EXPECT_FALSE(json_integer<int32_t>(json::parse("2147483648")));
  EXPECT_FALSE(json_integer<int32_t>(json::parse("-2147483649")));
  EXPECT_FALSE(json_integer<uint8_t>(json::parse("256")));
  EXPECT_FALSE(json_integer<int64_t>(json::parse("1.5")));
  EXPECT_FALSE(json_integer<int64_t>(json::parse("512.0")));  // floats only when asked for
  EXPECT_FALSE(json_integer<int64_t>(json::parse("\"3\"")));
  EXPECT_FALSE(json_integer<int64_t>(json()));
  EXPECT_FALSE(json_integer<int64_t>(json::parse("true")));
}

TEST(JsonInteger, IntegralFloatsWhenAskedFor) {
  EXPECT_EQ(json_integer<int64_t>(json::parse("512.0"), true), 512);
  EXPECT_EQ(json_integer<int32_t>(json::parse("-3e2"), true), -300);
  EXPECT_FALSE(json_integer<int64_t>(json::parse("512.5"), true));
  EXPECT_FALSE(json_integer<int64_t>(json::parse("9.3e18"), true));  // past 2^63
  EXPECT_EQ(json_integer<uint64_t>(json::parse("9.3e18"), true), uint64_t(9.3e18));
  EXPECT_FALSE(json_integer<uint64_t>(json::parse("1.8446744073709552e19"), true));  // 2^64
  EXPECT_FALSE(json_integer<int32_t>(json::parse("2147483648.0"), true));
  EXPECT_FALSE(json_integer<uint32_t>(json::parse("-1.0"), true));
}
