// util/shared_library.hpp: a library loaded on first use, its functions, and a clear reason when it is missing.
#include "util/shared_library.hpp"

#include <gtest/gtest.h>

#include <cstring>
#include <string>

TEST(SharedLibrary, LoadsAFunctionAndReportsAMissingLibraryOrSymbol) {
  std::string why;
  void* z = d2e::open_shared_library("libzstd.so.1", &why);
  ASSERT_NE(z, nullptr) << why;
  using VersionFn = unsigned (*)();
  auto version = reinterpret_cast<VersionFn>(d2e::shared_library_symbol(z, "ZSTD_versionNumber"));
  ASSERT_NE(version, nullptr);
  EXPECT_GE(version(), 10000u);  // 1.x.y
  EXPECT_EQ(d2e::shared_library_symbol(z, "no_such_function_in_zstd"), nullptr);
  EXPECT_EQ(d2e::shared_library_symbol(nullptr, "ZSTD_versionNumber"), nullptr);

  why.clear();
  EXPECT_EQ(d2e::open_shared_library("libd2e-no-such-library.so.7", &why), nullptr);
  EXPECT_NE(why.find("libd2e-no-such-library.so.7"), std::string::npos) << why;
}

TEST(SharedLibrary, FindsTheProgramsOwnCopyOfALibraryVariable) {
  // libc's `environ` is a variable the program shares with libc: the global lookup gives the live one.
  std::string why;
  void* c = d2e::open_shared_library("libc.so.6", &why);
  ASSERT_NE(c, nullptr) << why;
  auto* env = static_cast<char***>(d2e::shared_library_symbol(c, "environ"));
  ASSERT_NE(env, nullptr);
  extern char** environ;
  EXPECT_EQ(*env, environ);
}
